"""Sweeps on a real multi-node Ray cluster on this machine (Ray's own `ray.cluster_utils.Cluster`:
a head and worker "nodes", each a raylet with its CPUs) with an `mlflow server` as a separate
process, as the README's cluster recipe says.

- The driver joins with `--address`; work lands on every node (Ray's state API); the driver is
  SIGKILLed mid-sweep and the same command resumes and completes (no duplicate finished runs);
  labels equal an in-process run's with the same seeds; the store is read back over HTTP.
- `ray job submit`: the README's command, as written there (only addresses, paths and the sweep's
  name replaced), runs the sweep as a Ray job on the cluster: the job succeeds, every cell is
  recorded once, results land in the given folder, and the runs name the checkout's commit although
  the uploaded working dir has no .git.
- Node loss: worker nodes are removed mid-collection and mid-learning; the sweep finishes, every
  cell FINISHED exactly once, labels equal an undisturbed run's, every push id exactly once.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from components import dataset as ds
from components.config import REPO_ROOT
from components.objects import load_object
from orchestration.sweep.cells import expand
from orchestration.sweep.config import load_sweep

pytestmark = pytest.mark.ray

# a node's address given directly (Cluster's node arguments are not resolved the way ray.init's
# are): every server of the node binds to it
LOOPBACK = {"node_ip_address": "127.0.0.1"}


def _start_cluster(free_port, node: dict) -> Any:
    from ray.cluster_utils import Cluster

    dashboard_port = free_port()
    c = Cluster(initialize_head=True, enable_token_auth=False,
                head_node_args={**node, "num_cpus": 1, "gcs_server_port": free_port(), "include_dashboard": True,
                                "dashboard_host": "127.0.0.1", "dashboard_port": dashboard_port,
                                "dashboard_agent_listen_port": free_port()})
    c.dashboard_url = f"http://127.0.0.1:{dashboard_port}"
    c.add_node(**node, num_cpus=2, dashboard_agent_listen_port=free_port())
    c.wait_for_nodes()
    return c


@pytest.fixture
def default_cluster(free_port):
    """The same two nodes on Ray's default address (the machine's): Ray 2.61's job submission does
    not complete on a cluster whose nodes are on 127.0.0.1 (a `print` job waited 150 s and more)."""
    c = _start_cluster(free_port, {})
    try:
        yield c
    finally:
        c.shutdown()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory, free_port):
    """A head with 1 CPU (and the dashboard, for the state API and job submission) and a worker node with 2,
    every node on 127.0.0.1 (`LOOPBACK`: all their ports bind to loopback only).

    Every node gets its own free dashboard-agent port: on one machine they would all take Ray's
    default 52365, and the head's agent, when it loses that race (or any other Ray on the machine
    holds the port), runs without its HTTP server, so `ray job submit` answers "No available agent
    to submit job"."""
    c = _start_cluster(free_port, LOOPBACK)
    try:
        yield c
    finally:
        c.shutdown()


def _sweep_cmd(cfg_args: list[str], address: str, uri: str, results: Path) -> list[str]:
    return [sys.executable, "-m", "orchestration.cli.main", "sweep", "smoke", "--address", address, "--tracking-uri", uri,
            "--results-dir", str(results), *cfg_args]


@pytest.fixture(scope="module")
def check_labels(labelled_indices, reference_learning):
    def check_labels(results: Path, cfg, runs) -> None:
        """Every learning cell labelled what the same run in this process labels, with the same errors."""
        got = labelled_indices(results, cfg)
        for key, ref in reference_learning(cfg).items():
            assert got[key] == ref[-1]["labelled"], key
            np.testing.assert_allclose(runs[key].data.metrics["final_test_se2"], ref[-1]["test_se2"], rtol=1e-6)

    return check_labels


def _check_dataset(cfg) -> None:
    """Every push id of the collection exactly once; pushes equal a local collection of the same ids."""
    from orchestration.execution.collection import CollectJob, collect
    from orchestration.execution.runtime import LocalRuntime

    cell = next(c for c in expand(cfg) if c.kind == "data")
    c = cell.config
    df = ds.read(c["path"])
    assert sorted(df["push_id"]) == list(range(len(df))) and len(df) >= c["n"]
    ref_path = Path(c["path"]).with_name("local-reference.parquet")
    with LocalRuntime() as rt:
        collect(CollectJob(obj=load_object(c["object"]), n=10, seed=int(c["seed"]), out=ref_path,
                           sim=cell.spec.simulation), rt, progress=False)
    ref = ds.read(ref_path)
    cols = ["push_id", *ds.PUSH_COLUMNS, *ds.START_COLUMNS, *ds.EFFECT_COLUMNS, "status"]
    np.testing.assert_array_equal(df[cols].iloc[:10].to_numpy(), ref[cols].to_numpy())


def test_sweep_on_a_two_node_cluster_with_a_tracking_server_survives_a_killed_driver(
        cluster, tmp_path, check_recorded_sweep, mlflow_server, check_labels):
    from mlflow.tracking import MlflowClient
    from ray.util.state import list_actors

    data_dir = tmp_path / "datasets"
    args = ["--set", f"data.dir={data_dir}"]
    cfg = load_sweep("smoke", [f"data.dir={data_dir}"])
    results = tmp_path / "results"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO_ROOT), os.environ.get("PYTHONPATH", "")])}
    env.pop("RAY_ADDRESS", None)
    with mlflow_server(tmp_path / "server") as server:
        cmd = _sweep_cmd(args, cluster.address, server.url, results)
        # 1. the driver is killed (SIGKILL) once the first learning round is on disk
        driver = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        rounds = results / "sweeps" / "smoke"
        deadline = time.time() + 240
        while not list(rounds.glob("learn__*/rounds/round000.json")):
            assert driver.poll() is None, driver.stdout.read()
            assert time.time() < deadline, "no learning round within 240 s"
            time.sleep(0.2)
        driver.send_signal(signal.SIGKILL)
        driver.wait(timeout=30)
        # 2. the same command again resumes and completes
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=400)
        assert out.returncode == 0, out.stdout + out.stderr
        assert "0 failed" in out.stdout
        runs = check_recorded_sweep(server.url, cfg)  # exactly one FINISHED run per cell, over HTTP
        client = MlflowClient(server.url)
        exp = client.get_experiment_by_name("smoke").experiment_id
        killed = client.search_runs([exp], filter_string="attributes.status = 'KILLED'")
        assert killed, "the runs the killed driver left RUNNING are marked KILLED"
        check_labels(results, cfg, runs)
        _check_dataset(cfg)
    # 3. work landed on every node: the sweep's actors, by node (Ray's state API)
    # (by the dashboard's URL: given the GCS address 127.0.0.1, Ray's state client would look for it
    # on the machine's network address, where a loopback-only cluster does not listen)
    actors = list_actors(address=cluster.dashboard_url, limit=10000, detail=True, raise_on_missing_output=False)
    nodes = {a.node_id for a in actors if a.class_name in ("SimulatorActor", "LearnerActor", "PlannerActor")}
    all_nodes = {cluster.head_node.node_id, *(n.node_id for n in cluster.worker_nodes)}
    assert nodes == all_nodes, (nodes, all_nodes)


def test_the_test_cluster_listens_on_loopback_only(cluster, is_loopback):
    import psutil

    procs = [info.process.pid for node in [cluster.head_node, *cluster.worker_nodes]
             for infos in node.all_processes.values() for info in infos]
    tree = {p for pid in procs if psutil.pid_exists(pid)
            for p in [pid, *(c.pid for c in psutil.Process(pid).children(recursive=True))]}
    socks = {(c.laddr.ip, c.laddr.port) for c in psutil.net_connections(kind="inet")
             if c.pid in tree and c.status == psutil.CONN_LISTEN}
    assert len(socks) > 5  # gcs_server, raylets, agents, the dashboard…
    assert not [s for s in socks if not is_loopback(s[0])], socks


def _ppid(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])


def test_sweep_survives_losing_worker_nodes_mid_collection_and_mid_learning(cluster, tmp_path, check_recorded_sweep,
                                                                            check_labels, free_port):
    """Reproduces the reported hang (worker node removed mid-sweep: no progress, nothing said)."""
    from orchestration.execution.learners import LearnerActor
    from orchestration.sweep.driver import run_sweep

    lose_in_collection = cluster.add_node(**LOOPBACK, num_cpus=2, dashboard_agent_listen_port=free_port())
    lose_in_learning = cluster.add_node(**LOOPBACK, num_cpus=1, dashboard_agent_listen_port=free_port())
    cluster.wait_for_nodes()
    data_dir = tmp_path / "datasets"
    # each seed on its own learner, as many learners as learning cells: one of them lands on the node
    # to lose (seeds fitted together as a group would need fewer, and might all land elsewhere)
    cfg = load_sweep("smoke", [f"data.dir={data_dir}", "data.n_pool=250", "learning.seeds=[0,1]",
                               "resources.seeds_per_fit=1"])
    shards = data_dir / f"{Path(cfg.data.path_for('cracker_box')).name}.shards"
    removed: list[str] = []

    def remove_when_collecting() -> None:  # once the first shard is written, the node goes away
        deadline = time.time() + 240
        while time.time() < deadline and not list(shards.glob("shard-*.parquet")):
            time.sleep(0.05)
        cluster.remove_node(lose_in_collection, allow_graceful=False)
        removed.append("in collection")

    raylet_pids = {p.process.pid for p in lose_in_learning.all_processes.get("raylet", [])}

    def remove_when_learning(event, cell, rt, actor):  # a learner on that node starts a cell: node gone
        if (event == "start" and cell.kind == "learn" and len(removed) == 1 and actor.cls is LearnerActor
                and _ppid(actor.pid) in raylet_pids):
            cluster.remove_node(lose_in_learning, allow_graceful=False)
            removed.append(f"in learning ({cell.key})")

    watcher = threading.Thread(target=remove_when_collecting, daemon=True)
    watcher.start()
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    s = run_sweep(cfg, backend="ray", address=cluster.address, tracking_uri=uri, results_dir=tmp_path,
                  progress=False, hook=remove_when_learning)
    watcher.join(timeout=5)
    assert s.failed == 0 and s.done == s.total and s.restarts >= 1, s.describe()
    assert removed[0] == "in collection" and len(removed) == 2, removed
    runs = check_recorded_sweep(uri, cfg)
    check_labels(tmp_path, cfg, runs)
    _check_dataset(cfg)
    rounds = sorted((tmp_path / "sweeps" / "smoke").glob("learn__*/rounds/round*.json"))
    per_cell = {}
    for p in rounds:
        per_cell.setdefault(p.parent.parent.name, []).append(json.loads(p.read_text())["round"])
    assert all(v == list(range(cfg.learning.rounds + 1)) for v in per_cell.values()) and len(per_cell) == 4



def readme_job_command() -> str:
    """The README's `ray job submit` block, joined into one shell line."""
    text = (REPO_ROOT / "README.md").read_text()
    blocks = [b.split("```", 1)[0] for b in text.split("```bash\n")[1:]]
    (block,) = [b for b in blocks if b.lstrip().startswith("ray job submit")]
    return " ".join(line.rstrip().removesuffix("\\").strip() for line in block.strip().splitlines())


def test_the_readme_ray_job_submit_command_runs_the_sweep_as_a_job_on_the_cluster(default_cluster, tmp_path,
                                                                                  mlflow_server, check_recorded_sweep):
    cluster = default_cluster
    from orchestration.store.tracking import TAG_GIT_COMMIT, git_commit

    results = tmp_path / "results"
    cfg = load_sweep("smoke", [f"data.dir={results / 'datasets'}"])
    with mlflow_server(tmp_path / "server") as server:
        cmd = readme_job_command()
        for old, new in [("http://127.0.0.1:8265", cluster.dashboard_url), ("http://127.0.0.1:5000", server.url),
                         ("sweep paper", "sweep smoke"), ('"$PWD/results', f'"{results}'),
                         # the job runs `python` from the PATH the nodes were started with; a user has
                         # the project's environment active there, the test names its interpreter
                         (" python -m ", f" {sys.executable} -m ")]:
            assert old in cmd, (old, cmd)
            cmd = cmd.replace(old, new)
        env = {k: v for k, v in os.environ.items() if k not in ("RAY_ADDRESS", "PYTHONPATH")}
        # the `ray` CLI of the project's environment, as with that environment active (`make test`
        # runs .venv/bin/python without activating it)
        env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
        out = subprocess.run(["bash", "-c", cmd], cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=500)
        assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-4000:]
        assert "succeeded" in out.stdout + out.stderr
        runs = check_recorded_sweep(server.url, cfg)  # exactly one FINISHED run per cell, over HTTP
    commit = git_commit()
    if commit != "unknown":  # a clean clone names its commit; the job's copy has no .git
        assert {r.data.tags[TAG_GIT_COMMIT].removesuffix("-dirty") for r in runs.values()} == {commit.removesuffix("-dirty")}
    assert list((results / "sweeps" / "smoke").glob("learn__*/rounds/round000.json")), "results in --results-dir"
    assert list((results / "datasets").glob("*.parquet")), "datasets in data.dir"
