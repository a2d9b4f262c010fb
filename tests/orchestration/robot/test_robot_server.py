"""The robot server under faults and hostile requests, with real server processes on 127.0.0.1:

- SIGTERM or SIGINT mid-batch: the push in progress finishes and is stored, the rest of the batch
  is answered `shutting_down`, the process exits 0 with no traceback, and nothing is pushed after
  it; restarted on the same store, the batch completes with each push executed once;
- one server per store: a second one is refused in one line naming the first;
- the user's executor is loaded without the working directory first on sys.path (a stray
  `uvicorn.py` beside it is never imported); token file and store are created 0600;
- ids beyond SQLite's integers, unknown routes, wrong methods, bodies that do not parse and
  bodies over the size limit (declared or streamed) are `ErrorReply`s, never 500s; an executor
  whose reset raises is `executor_failed`, which the learner does not ask again; a push that
  raises SystemExit is a failed label, the server goes on serving;
- the bad-request table: a pose a request commands (a push's start, a reset's target) that is not
  finite or out of range (an angle of 1e300, degrees, millimetres) is a 400 naming its field, and
  the simulator executor behind it never runs;
- a batch holding a conflicting push id is refused before any of its pushes is executed;
- a client holding a connection open (a body never sent) does not keep a stopped server alive.
A stand-in executor that sleeps `pace` seconds per push keeps each test to seconds.
"""

from __future__ import annotations

import json
import signal
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import requests

SLOW = '''
import time


class Slow:
    """Moves the object `distance` along x, taking `pace` seconds per push; its reset fails."""

    def __init__(self, pace=0.2):
        self.pace = float(pace)

    def push(self, command):
        time.sleep(self.pace)
        if command.distance == 0.25:
            raise SystemExit("robot SDK: emergency stop")  # what some robot SDKs do on a fault
        return (0.0, 0.0, 0.0), (command.distance, 0.0, 0.0)

    def reset(self, pose):
        raise RuntimeError("the gripper is open")
'''


def batch(n: int, run: str = "r") -> dict:
    return {"run": run, "pushes": [{"push_id": i, "side": 0, "offset": 0.0, "distance": 0.05} for i in range(n)]}


@pytest.fixture
def slow(tmp_path: Path) -> Path:
    """A folder holding the stand-in executor `slow:Slow`."""
    (tmp_path / "slow.py").write_text(SLOW)
    return tmp_path


@pytest.fixture(scope="module")
def shared(module_robot, tmp_path_factory):
    """One `slow:Slow` server (pace 0) that the request tests share, started by the installed
    console script (which, unlike `python -m`, puts no folder on sys.path, as a user runs it) from
    a folder that also holds a stray `uvicorn.py`."""
    folder = tmp_path_factory.mktemp("user")
    (folder / "slow.py").write_text(SLOW)
    marker = folder / "stray-imported"
    (folder / "uvicorn.py").write_text(f"open({str(marker)!r}, 'w').close()\nraise SystemExit('stray uvicorn')\n")
    return module_robot("--executor", "slow:Slow", "--option", "pace=0", cwd=folder, console=True), marker


def wait_until(what, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not what():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_mid_batch_settles_the_push_in_progress_and_pushes_nothing_after(robot, slow, sig) -> None:
    server = robot("--executor", "slow:Slow", "--option", "pace=0.3", cwd=slow)
    reply: dict = {}

    def ask() -> None:
        r = requests.post(server.url + "/v1/label", json=batch(8), headers=server.auth(), timeout=60)
        reply.update(status=r.status_code, body=r.json())

    asker = threading.Thread(target=ask)
    asker.start()
    wait_until(lambda: len(server.rows("labels")) >= 2)
    assert server.proc is not None
    server.proc.send_signal(sig)
    asker.join(timeout=30)
    assert server.proc.wait(timeout=30) == 0
    done = server.rows("labels")
    assert 2 <= len(done) < 8 and sorted(done) == sorted(server.rows("executions"))  # the one in progress finished
    assert reply["status"] == 503 and reply["body"]["error"] == "shutting_down"
    assert f"{len(done)} of the batch's 8 pushes were labelled" in reply["body"]["message"]
    err = server.err.read_text()
    assert "Traceback" not in err and "CancelledError" not in err, err
    assert f"stopped ({signal.Signals(sig).name}); {len(done)} labels" in err
    time.sleep(0.6)  # two paces: a worker left pushing would have stored another label
    assert len(server.rows("labels")) == len(done)

    if sig != signal.SIGTERM:
        return  # one restart shows the replay
    server.start()  # back on the same store: the stored labels are replayed, the rest pushed once
    labels = requests.post(server.url + "/v1/label", json=batch(8), headers=server.auth(), timeout=60).json()["labels"]
    assert [lab["replayed"] for lab in labels] == [True] * len(done) + [False] * (8 - len(done))
    assert len(server.rows("executions")) == 8


def test_a_second_server_on_one_store_is_refused(shared, capsys) -> None:
    from orchestration.cli.main import main

    first = shared[0]
    assert first.proc is not None
    executed = first.rows("executions")
    rc = main(["robot", "serve", "--executor", "sim", "--object", "cracker_box", "--port", "0",
               "--token-file", str(first.token_file), "--store", str(first.store)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert f"--store {first.store} is being written by pid {first.proc.pid}" in err
    assert first.rows("executions") == executed


def test_the_executor_loads_without_shadowing_the_servers_imports(shared) -> None:
    """The user's module is loaded, the stray uvicorn.py beside it is not: the server's own serves."""
    server, marker = shared
    labels = requests.post(server.url + "/v1/label", json=batch(2, "shadow"), headers=server.auth(),
                           timeout=30).json()["labels"]
    assert [lab["status"] for lab in labels] == ["ok", "ok"]
    assert not marker.exists()
    for f in (server.token_file, server.store):  # created for this user only
        assert f.stat().st_mode & 0o777 == 0o600, f


def test_hostile_requests_are_protocol_errors(shared) -> None:
    server = shared[0]
    auth = server.auth()
    executed = server.rows("executions")

    def post(path: str, **kw) -> requests.Response:
        return requests.post(server.url + path, headers={**auth, **kw.pop("headers", {})}, timeout=30, **kw)

    def error_of(r: requests.Response) -> str:
        body = r.json()
        assert set(body) == {"error", "message"}, body  # the protocol's ErrorReply, not {"detail": ...}
        return body["error"]

    big = [{"push_id": 2**63}, {"push_id": 1e30}, {"push_id": 0, "attempt": 2**64}]
    for fields in big:
        r = post("/v1/label", json={"run": "big", "pushes": [{"side": 0, "offset": 0.0, "distance": 0.05, **fields}]})
        assert r.status_code == 400 and error_of(r) == "bad_request", r.text
        assert r.json()["message"].startswith(f"body.pushes.0.{next(iter(fields)) if len(fields) == 1 else 'attempt'}:")
    for fields in [{"side": True}, {"push_id": "1"}, {"offset": "0.1"}]:  # JSON of the wrong type: not coerced
        r = post("/v1/label", json={"run": "lax", "pushes": [{"push_id": 1, "side": 0, "offset": 0.0, "distance": 0.05,
                                                              **fields}]})
        assert r.status_code == 400 and error_of(r) == "bad_request", (fields, r.text)
    r = post("/v1/label", data="{", headers={"Content-Type": "application/json"})
    assert r.status_code == 400 and error_of(r) == "bad_request"
    r = requests.get(server.url + "/v1/nothing", headers=auth, timeout=30)
    assert r.status_code == 404 and error_of(r) == "not_found" and "GET /v1/info" in r.json()["message"]
    r = requests.get(server.url + "/v1/label", headers=auth, timeout=30)
    assert r.status_code == 405 and error_of(r) == "not_found"
    r = post("/v1/reset", json={})
    assert r.status_code == 502 and error_of(r) == "executor_failed"
    assert "RuntimeError: the gripper is open" in r.json()["message"]
    assert server.rows("executions") == executed
    assert requests.get(server.url + "/v1/info", headers=auth, timeout=30).status_code == 200  # still serving


PUSH = {"push_id": 0, "side": 0, "offset": 0.0, "distance": 0.05}
NAN, INF = float("nan"), float("inf")


def pushes_from(*starts: tuple[float, float, float]) -> dict:
    """A label request of one push per start pose (x, y, θ), push ids 0, 1, …"""
    return {"run": "p", "pushes": [{**PUSH, "push_id": i, "start": dict(zip(("x", "y", "theta"), s))}
                                   for i, s in enumerate(starts)]}


# the robot bad-request table: (id, route, body — json.dumps writes NaN and Infinity as JavaScript does —,
# the field its 400 names)
BAD_REQUESTS = [
    ("start-angle-1e300", "/v1/label", pushes_from((0.0, 0.0, 1e300)), "body.pushes.0.start.theta"),
    ("start-angle-in-degrees", "/v1/label", pushes_from((0.0, 0.0, -90.0)), "body.pushes.0.start.theta"),
    ("start-x-in-millimetres", "/v1/label", pushes_from((350.0, 0.0, 0.0)), "body.pushes.0.start.x"),
    ("start-y-nan", "/v1/label", pushes_from((0.0, NAN, 0.0)), "body.pushes.0.start.y"),
    ("second-start-angle-infinite", "/v1/label", pushes_from((0.0, 0.0, 0.0), (0.0, 0.0, INF)),
     "body.pushes.1.start.theta"),
    ("reset-angle-1e300", "/v1/reset", {"pose": {"x": 0.0, "y": 0.0, "theta": 1e300}}, "body.pose.theta"),
    ("reset-x-nan", "/v1/reset", {"pose": {"x": NAN, "y": 0.0, "theta": 0.0}}, "body.pose.x"),
]


@pytest.fixture(scope="module")
def sim_server(module_robot):
    """`robot serve --executor sim` shared by the bad-request table."""
    return module_robot("--executor", "sim", "--object", "cracker_box")


@pytest.mark.parametrize("route, body, field", [pytest.param(r, b, f, id=i) for i, r, b, f in BAD_REQUESTS])
def test_a_bad_request_is_a_400_naming_its_field_and_executes_nothing(sim_server, route, body, field) -> None:
    executed = sim_server.rows("executions")
    r = requests.post(sim_server.url + route, data=json.dumps(body), timeout=30,
                      headers={**sim_server.auth(), "Content-Type": "application/json"})
    assert r.status_code == 400, r.text
    assert set(r.json()) == {"error", "message"} and r.json()["error"] == "bad_request", r.text
    assert r.json()["message"].startswith(f"{field}:"), r.text
    assert sim_server.rows("executions") == executed  # refused before the simulator was asked


def test_the_sim_executor_pushes_from_a_start_within_the_bounds(sim_server) -> None:
    """The table's bounds refuse no usable pose: a start at θ = 6 rad (past π, within 2π) and a reset there run."""
    r = requests.post(sim_server.url + "/v1/label", timeout=60, headers=sim_server.auth(),
                      json={"run": "in-range", "pushes": [{**PUSH, "start": {"x": 0.1, "y": -0.1, "theta": 6.0}}]})
    assert r.status_code == 200 and r.json()["labels"][0]["status"] == "ok", r.text
    assert r.json()["labels"][0]["start"] == {"x": 0.1, "y": -0.1, "theta": 6.0}
    r = requests.post(sim_server.url + "/v1/reset", timeout=60, headers=sim_server.auth(),
                      json={"pose": {"x": 0.0, "y": 0.0, "theta": -6.0}})
    assert r.status_code == 200 and r.json()["pose"]["theta"] == -6.0, r.text


def test_a_failed_reset_stops_the_learner_at_once(shared) -> None:
    from orchestration.execution.remote_labeller import LabellerProtocolError, RemoteLabelsConfig, RobotClient

    server = shared[0]
    sleeps: list[float] = []
    client = RobotClient(RemoteLabelsConfig(url=server.url), server.token(), sleep=sleeps.append)
    with pytest.raises(LabellerProtocolError, match="executor_failed: the executor's reset raised RuntimeError"):
        client.reset(None)
    assert sleeps == [] and client.waits == 0  # not asked again


def test_a_stalled_client_does_not_keep_a_stopped_server_alive(robot, slow) -> None:
    from orchestration.robot.server import REPLY_GRACE

    server = robot("--executor", "slow:Slow", "--option", "pace=0", cwd=slow)
    with socket.create_connection(("127.0.0.1", server.port)) as stalled:
        stalled.sendall(b"POST /v1/label HTTP/1.1\r\nHost: robot\r\nAuthorization: Bearer " + server.token().encode()
                        + b"\r\nContent-Type: application/json\r\nContent-Length: 1000\r\n\r\n{\"run\"")
        time.sleep(0.5)
        assert server.proc is not None
        server.proc.send_signal(signal.SIGTERM)
        assert server.proc.wait(timeout=REPLY_GRACE + 30) == 0  # before: waited for the body as long as it stayed open
    err = server.err.read_text()
    assert "Traceback" not in err and "CancelledError" not in err and "stopped (SIGTERM)" in err, err


def test_bodies_over_the_limit_are_refused_as_they_arrive(shared) -> None:
    from orchestration.robot.server import MAX_BODY

    server = shared[0]
    head = b'{"run": "big", "pushes": [{"push_id": 0, "side": 0, "offset": 0.0, "distance": 0.05}]'
    headers = {**server.auth(), "Content-Type": "application/json"}

    def streamed() -> Iterator[bytes]:  # no Content-Length: chunked
        yield head
        for _ in range(MAX_BODY // 2**20 + 1):
            yield b" " * 2**20
        yield b"}"

    for body in (head + b" " * MAX_BODY + b"}", streamed()):
        r = requests.post(server.url + "/v1/label", data=body, headers=headers, timeout=60)
        assert r.status_code == 413 and r.json()["error"] == "bad_request", r.text
        assert f"over {MAX_BODY} bytes" in r.json()["message"]
    assert ("big", 0, 0) not in server.rows("executions")


def test_a_conflicting_batch_executes_nothing_and_a_push_raising_systemexit_fails_alone(shared) -> None:
    server = shared[0]
    url, auth = server.url + "/v1/label", server.auth()
    assert requests.post(url, json=batch(1, "conflict"), headers=auth, timeout=30).status_code == 200
    executed = server.rows("executions")
    clash = {"run": "conflict", "pushes": [{"push_id": 5, "side": 0, "offset": 0.0, "distance": 0.05},
                                           {"push_id": 0, "side": 1, "offset": 0.0, "distance": 0.05}]}
    r = requests.post(url, json=clash, headers=auth, timeout=30)
    assert r.status_code == 409 and r.json()["error"] == "conflict", r.text
    assert server.rows("executions") == executed  # push 5 was not pushed before the refusal

    stop = {"run": "sdk", "pushes": [{"push_id": 0, "side": 0, "offset": 0.0, "distance": 0.25}]}
    (label,) = requests.post(url, json=stop, headers=auth, timeout=30).json()["labels"]
    assert label["status"] == "failed" and label["reason"] == "the executor raised SystemExit: robot SDK: emergency stop"
    assert requests.post(url, json=batch(1, "sdk-after"), headers=auth, timeout=30).json()["labels"][0]["status"] == "ok"
