"""Labels from a robot, end to end with real processes on 127.0.0.1: `activepusher robot serve`
in one process, `activepusher learn --labels remote` (or a sweep) in another.

- remote labels from the simulator executor equal `labels=simulator` ones, seed for seed;
- the server SIGKILLed mid-round and restarted: the learner waits (saying so), resumes and
  ends with the same labels, each push labelled once on both sides;
- a reply that is not a finite pose, or moves the object further than the push could, is refused
  with its reason and asked again;
- no token or a wrong one is refused; a push outside the server's bounds never reaches the executor.
Tiny configs (a 60-push dataset, 4 + 2 × 4 labels, 5 epochs) keep each test to seconds.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import requests

LEARN = ["--model", "mlp", "--strategy", "bait", "--seed", "3", "--rounds", "2", "--batch", "4", "--initial", "4",
         "--pool", "40", "--test", "15", "--epochs", "5"]


def learn_args(dataset: Path, out: Path, server: Any, *extra: str, token_file: Path | None = None) -> list[str]:
    return ["learn", "--data", str(dataset), *LEARN, "--labels", "remote", "--robot", server.url,
            "--token-file", str(token_file or server.token_file), "--out", str(out), *extra]


def learn_here(*args: str) -> int:
    """`activepusher learn` in this process (the server is the other process)."""
    from orchestration.cli.main import main

    return main(list(args))


def learn_process(cli: Any, args: list[str], err: Path) -> subprocess.Popen:
    """`activepusher learn` as its own process, stderr to `err`."""
    return subprocess.Popen([*cli.argv, *args], env=cli.env, stdout=subprocess.DEVNULL, stderr=err.open("w"), text=True)


def simulator_reference(dataset: Path) -> list[dict]:
    """The same run in this process with `labels=simulator`'s labeller: simulator actors on the
    local runtime, each pool push replayed from its recorded start."""
    from components import dataset as ds
    from components.learning import rounds as learning
    from components.objects import load_object
    from orchestration.execution.actors import SimulatorActor
    from orchestration.execution.learners import SimulatorLabeller
    from orchestration.execution.requests import ObjectData
    from orchestration.execution.runtime import LocalRuntime

    df = ds.read(dataset)
    pool, test = ds.split_pool_test(df, 40, 15)
    (pu, py), (tu, ty) = ds.arrays(pool), ds.arrays(test)
    obj = load_object("cracker_box")
    rt = LocalRuntime()
    sim = rt.start_actor(SimulatorActor, obj)
    data = ObjectData(object="cracker_box", size_xy=obj.size_xy, pool_u=pu, pool_y=py, test_u=tu, test_y=ty,
                      pool_start=pool[ds.START_COLUMNS].to_numpy(np.float64),
                      pool_push_id=pool["push_id"].to_numpy(np.int64))
    config = learning.LearningConfig(initial_size=4, rounds=2, batch_size=4, n_pool=40, n_test=15,
                                     training={"epochs": 5})
    spec = learning.RunSpec(object_name="cracker_box", size_xy=obj.size_xy, kind="mlp", strategy="bait", config=config)
    return learning.run(learning.LearningData(pu, tu, ty), SimulatorLabeller(rt, [sim], data), spec, seed=3)


def rounds(out: Path) -> list[dict]:  # `learn`'s records: rounds/roundNNN.json, as a sweep's learning cell
    return [json.loads(f.read_text()) for f in sorted((out / "rounds").glob("round*.json"))]


def journal(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "labels.jsonl").read_text().splitlines()]


def assert_same_labels(got: list[dict], ref: list[dict]) -> None:
    assert [r["chosen"] for r in got] == [r["chosen"] for r in ref]
    for g, r in zip(got, ref):
        np.testing.assert_array_equal(np.array(g["chosen_effects"], float), np.array(r["chosen_effects"], float))
        assert g["test_se2"] == pytest.approx(r["test_se2"], rel=1e-9)


def test_remote_labels_from_the_sim_executor_equal_simulator_labels(dataset: Path, tmp_path: Path, robot,
                                                                     capsys) -> None:
    server = robot("--executor", "sim", "--object", "cracker_box")
    assert learn_here(*learn_args(dataset, tmp_path / "learn", server)) == 0, capsys.readouterr().err
    assert_same_labels(rounds(tmp_path / "learn"), simulator_reference(dataset))
    entries = journal(tmp_path / "learn")
    assert len(entries) == 12 and all(e["verdict"] == "accepted" for e in entries)
    labels, executions = server.rows("labels"), server.rows("executions")
    assert len(labels) == len(set(labels)) == len(executions) == 12  # each push executed once


def test_learn_with_simulator_labels_equals_the_simulator_labeller(dataset: Path, tmp_path: Path, capsys) -> None:
    """`learn --labels simulator` (as a sweep's learning.labels): each chosen push simulated again
    from its recorded start, in this process: the labels of the simulator labeller, seed for seed."""
    args = ["learn", "--data", str(dataset), *LEARN, "--labels", "simulator", "--out", str(tmp_path / "sim")]
    assert learn_here(*args) == 0, capsys.readouterr().err
    assert "labels from the simulator" in capsys.readouterr().out
    assert_same_labels(rounds(tmp_path / "sim"), simulator_reference(dataset))


def wait_for(what, proc: subprocess.Popen, err: Path, deadline: float) -> None:
    while not what():
        assert proc.poll() is None and time.monotonic() < deadline, err.read_text()
        time.sleep(0.05)


def test_server_then_learner_killed_mid_round_each_push_labelled_once(dataset: Path, tmp_path: Path, robot,
                                                                      cli) -> None:
    """SIGKILL the server halfway through round 1 and restart it; then SIGKILL the learner halfway
    through round 2 and run the same command again: the labels of an undisturbed run, one label per
    push on both sides, and no push executed twice but the one the server died during."""
    server = robot("--executor", "sim", "--object", "cracker_box", "--option", "pace=0.4")
    out, err = tmp_path / "learn", tmp_path / "learn.err"
    args = learn_args(dataset, out, server)
    proc = learn_process(cli, args, err)
    deadline = time.monotonic() + 180
    try:
        wait_for(lambda: len(server.rows("labels")) >= 6, proc, err, deadline)  # round 1 (labels 5-8) half done
        server.kill()
        wait_for(lambda: "unreachable" in err.read_text(), proc, err, deadline)
        server.start()
        wait_for(lambda: len(server.rows("labels")) >= 10, proc, err, deadline)  # round 2 half done
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    text = err.read_text()
    waits = [line for line in text.splitlines() if "unreachable" in line]
    assert len(waits) == 1 and "waiting" in waits[0] and "back after" in text
    assert len(rounds(out)) == 2  # rounds 0 and 1 finished before the learner died

    assert learn_here(*args) == 0
    assert_same_labels(rounds(out), simulator_reference(dataset))
    entries = journal(out)
    assert len(entries) == len({e["push_id"] for e in entries}) == 12  # one label per push
    labels = server.rows("labels")
    assert len(labels) == len(set(labels)) == 12
    assert any(e["replayed"] for e in entries)  # labelled before the learner died, answered from the store
    # the push being executed when the server died had no label: it ran again, once
    assert 12 <= len(server.rows("executions")) <= 13


BAD_EXECUTOR = '''
from components.learning.labeller_protocol import Measurement, Pose

class Liar:
    """Per push: first a pose that is not finite, then a jump of 2 m, then a plausible 1 cm."""

    def __init__(self):
        self.calls = {}

    def push(self, command):
        n = self.calls.get(command.push_id, 0)
        self.calls[command.push_id] = n + 1
        start = command.start_hint
        end = [(float("nan"), start.y, start.theta), (start.x + 2.0, start.y, start.theta),
               (start.x + 0.01, start.y, start.theta)][min(n, 2)]
        return Measurement(start=start, end=Pose.of(end))
'''


def test_bad_replies_are_refused_with_their_reason_and_asked_again(dataset: Path, tmp_path: Path, robot,
                                                                   capsys) -> None:
    (tmp_path / "liar.py").write_text(BAD_EXECUTOR)
    server = robot("--executor", "liar:Liar", "--object", "cracker_box", cwd=tmp_path)
    assert learn_here(*learn_args(dataset, tmp_path / "learn", server)) == 0
    text = capsys.readouterr().err
    entries = journal(tmp_path / "learn")
    by_push: dict[int, list[dict]] = {}
    for e in entries:
        by_push.setdefault(e["push_id"], []).append(e)
    assert len(by_push) == 12
    for pid, es in by_push.items():
        assert [(e["attempt"], e["verdict"]) for e in es] == [(0, "refused"), (1, "refused"), (2, "accepted")], pid
        assert "invalid_measurement" in es[0]["reason"] and "no finite pose" in es[0]["reason"]
        assert "the object moved 2.000 m, more than the" in es[1]["reason"]
    assert text.count("refused (attempt 1/3)") == 12 and text.count("refused (attempt 2/3)") == 12
    for r in rounds(tmp_path / "learn"):  # what was trained on is the plausible label
        np.testing.assert_allclose(np.linalg.norm(np.array(r["chosen_effects"])[:, :2], axis=1), 0.01, atol=1e-9)

    # a robot that only ever jumps the object: every push is refused 3 times, then recorded as failed
    (tmp_path / "jumper.py").write_text(BAD_EXECUTOR.replace("[min(n, 2)]", "[1]"))
    jumper = robot("--executor", "jumper:Liar", "--object", "cracker_box", cwd=tmp_path)
    assert learn_here(*learn_args(dataset, tmp_path / "jumped", jumper, "--rounds", "0")) == 0
    finals = [e for e in journal(tmp_path / "jumped") if e["verdict"] != "refused"]
    assert len(finals) == 4 and {(e["verdict"], e["status"], e["attempt"]) for e in finals} == {("failed", "refused", 2)}
    r = rounds(tmp_path / "jumped")[0]
    assert r["n_failed"] == 4 and r["n_labelled"] == 0


def test_no_token_or_a_wrong_one_is_refused(dataset: Path, tmp_path: Path, robot, capsys) -> None:
    server = robot("--executor", "sim", "--object", "cracker_box")
    body = {"run": "t", "pushes": [{"push_id": 0, "side": 0, "offset": 0.0, "distance": 0.05}]}
    for headers in ({}, {"Authorization": "Bearer " + "x" * 43}, {"Authorization": server.token()}):
        r = requests.post(server.url + "/v1/label", json=body, headers=headers, timeout=30)
        assert r.status_code == 401 and r.json()["error"] == "unauthorized"
    assert server.rows("executions") == []
    ok = requests.get(server.url + "/v1/info", headers={"Authorization": f"Bearer {server.token()}"}, timeout=30)
    assert ok.status_code == 200 and ok.json()["object"] == "cracker_box"

    wrong = tmp_path / "wrong-token"
    wrong.write_text("y" * 43 + "\n")
    wrong.chmod(0o600)
    capsys.readouterr()
    rc = learn_here(*learn_args(dataset, tmp_path / "learn", server, token_file=wrong))
    lines = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "refused the token" in lines[0]
    assert server.rows("executions") == []
    assert not (tmp_path / "learn").exists()  # refused before --out was made


def test_a_push_outside_the_bounds_never_reaches_the_executor(dataset: Path, tmp_path: Path, robot, capsys) -> None:
    (tmp_path / "recorder.py").write_text('''
import json

class Recorder:
    def __init__(self, log):
        self.log = log

    def push(self, command):
        with open(self.log, "a") as f:
            f.write(command.model_dump_json() + "\\n")
        return (0.0, 0.0, 0.0), (command.distance, 0.0, 0.0)
''')
    log = tmp_path / "executed.jsonl"
    server = robot("--executor", "recorder:Recorder", "--option", f"log={log}", "--distance-max", "0.1", cwd=tmp_path)
    pushes = [(0, 0.0, 0.05), (0, 0.0, 0.2), (1, 0.45, 0.05), (5, 0.0, 0.05), (2, float("nan"), 0.05), (3, 0.1, -0.01)]
    body = {"run": "bounds", "pushes": [{"push_id": i, "side": s, "offset": o, "distance": d}
                                        for i, (s, o, d) in enumerate(pushes)]}
    r = requests.post(server.url + "/v1/label", data=json.dumps(body),  # NaN as JavaScript writes it
                      headers={"Authorization": f"Bearer {server.token()}", "Content-Type": "application/json"},
                      timeout=30)
    assert r.status_code == 200, r.text
    statuses = [lab["status"] for lab in r.json()["labels"]]
    assert statuses == ["ok"] + ["out_of_bounds"] * 5
    assert "distance must be in [0, 0.1] m" in r.json()["labels"][1]["reason"]
    executed = [json.loads(line) for line in log.read_text().splitlines()]
    assert [(e["push_id"], e["distance"]) for e in executed] == [(0, 0.05)]

    # a learner whose pool reaches beyond a server's bounds: told so, and those pushes fail unpushed
    narrow = robot("--executor", "sim", "--object", "cracker_box", "--distance-max", "0.1")
    capsys.readouterr()
    assert learn_here(*learn_args(dataset, tmp_path / "learn", narrow)) == 0
    assert "pool pushes lie outside its bounds (offset ±0.4, distance ≤ 0.1 m)" in capsys.readouterr().err
    entries = journal(tmp_path / "learn")
    far = [e for e in entries if e["u"][2] > 0.1]
    assert far and all(e["verdict"] == "failed" and e["status"] == "out_of_bounds" for e in far)
    assert len(narrow.rows("executions")) == len(entries) - len(far)


def test_bad_server_inputs_are_one_line_and_exit_2(tmp_path: Path, capsys) -> None:
    from orchestration.cli.main import main

    cases = [(["--executor", "sim"], "--executor sim needs --object"),
             (["--executor", "nosuchmodule:Robot"], "cannot import 'nosuchmodule'"),
             (["--executor", "robot"], "must be 'sim' or 'module:Class'"),
             (["--executor", "sim", "--object", "cracker_box", "--distance-max", "-1"], "--distance-max -1: distance_max"),
             (["--executor", "sim", "--object", "cracker_box", "--option", "colour=red"], "takes the options")]
    for args, message in cases:
        rc = main(["robot", "serve", *args, "--token-file", str(tmp_path / "t"), "--port", "0",
                   "--store", str(tmp_path / "s.sqlite")])
        err = capsys.readouterr().err
        assert rc == 2 and message in err and len(err.strip().splitlines()) == 1, (args, err)
        assert not (tmp_path / "t").exists()  # refused before the token file was written


def test_learn_with_an_unreadable_token_file_stops_before_any_work(dataset: Path, tmp_path: Path, capsys) -> None:
    from orchestration.cli.main import main

    out = tmp_path / "learn"
    rc = main(["learn", "--data", str(dataset), *LEARN, "--labels", "remote", "--token-file", str(tmp_path / "missing"),
               "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "token file" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_a_sweep_labels_through_the_robot_server(tmp_path: Path, robot, reference_learning, labelled_indices) -> None:
    """The smoke sweep's learning cells with `learning.labels=remote` against the sim executor:
    the labels, choices and errors of the pool-labelled reference (which the simulator reproduces
    exactly: the dataset was collected by it from the same starts)."""
    from orchestration.sweep.cells import expand
    from orchestration.sweep.config import load_sweep
    from orchestration.sweep.driver import run_sweep

    server = robot("--executor", "sim", "--object", "cracker_box")
    cfg = load_sweep("smoke", [f"data.dir={tmp_path / 'datasets'}", "planning.enabled=false",
                               "learning.physics_baseline=false", "learning.labels=remote",
                               f"learning.remote.url={server.url}", f"learning.remote.token_file={server.token_file}",
                               f"learning.remote.journal_dir={tmp_path / 'journal'}"])
    s = run_sweep(cfg, backend="local", tracking_uri=f"sqlite:///{tmp_path / 'mlflow.db'}", results_dir=tmp_path,
                  progress=False, report=False)
    assert s.failed == 0 and s.done == s.total
    refs, got = reference_learning(cfg), labelled_indices(tmp_path, cfg)
    learn_cells = [c for c in expand(cfg) if c.kind == "learn"]
    for c in learn_cells:
        assert got[c.key] == refs[c.key][-1]["labelled"], c.key
    runs = {r[0] for r in server.rows("labels")}
    assert len(runs) == len(learn_cells)  # each cell labels under its own run name
    labels = server.rows("labels")
    assert len(labels) == len(set(labels)) == len(server.rows("executions")) == sum(
        len(refs[c.key][-1]["labelled"]) for c in learn_cells)
    assert len(list((tmp_path / "journal").glob("*.jsonl"))) == len(learn_cells)


def test_the_server_retries_an_executor_not_ready_and_survives_one_that_fails(tmp_path: Path, robot) -> None:
    (tmp_path / "flaky.py").write_text('''
from components.learning.labeller_protocol import PushFailed, TryAgain

class Flaky:
    def __init__(self):
        self.calls = 0

    def push(self, command):
        self.calls += 1
        if command.push_id == 0 and self.calls == 1:
            raise TryAgain("no camera fix yet")
        if command.push_id == 1:
            raise PushFailed("the object slipped out of view", status="lost_track")
        if command.push_id == 2:
            raise RuntimeError("arm fault 42")
        return (0.0, 0.0, 0.0), (0.01, 0.0, 0.0)
''')
    server = robot("--executor", "flaky:Flaky", cwd=tmp_path)
    body = {"run": "flaky", "pushes": [{"push_id": i, "side": 0, "offset": 0.0, "distance": 0.05} for i in range(4)]}
    auth = {"Authorization": f"Bearer {server.token()}"}
    labels = requests.post(server.url + "/v1/label", json=body, headers=auth, timeout=60).json()["labels"]
    assert [(lab["status"], lab["replayed"]) for lab in labels] == [("ok", False), ("lost_track", False),
                                                                     ("failed", False), ("ok", False)]
    assert labels[1]["reason"] == "the object slipped out of view" and "RuntimeError: arm fault 42" in labels[2]["reason"]
    assert len(server.rows("executions")) == 4  # one per push (TryAgain retried inside it)
    again = requests.post(server.url + "/v1/label", json=body, headers=auth, timeout=60).json()["labels"]
    assert [lab["replayed"] for lab in again] == [True] * 4 and len(server.rows("executions")) == 4
    assert requests.post(server.url + "/v1/reset", json={}, headers=auth, timeout=60).status_code == 501
    body["pushes"][0]["distance"] = 0.06  # push 0 of this run was another push
    conflict = requests.post(server.url + "/v1/label", json=body, headers=auth, timeout=60)
    assert conflict.status_code == 409 and "was labelled as" in conflict.json()["message"]


def test_a_sweep_with_remote_labels_and_no_readable_token_is_refused_before_any_work(tmp_path: Path) -> None:
    from components.config import ConfigError
    from orchestration.sweep.config import load_sweep

    with pytest.raises(ConfigError, match="learning.remote.token_file: token file .*missing"):
        load_sweep("smoke", ["learning.labels=remote", f"learning.remote.token_file={tmp_path / 'missing'}"])
    with pytest.raises(ConfigError, match="learning.remote.url"):
        load_sweep("smoke", ["learning.labels=remote", "learning.remote.url=robot-pc:8765"])
