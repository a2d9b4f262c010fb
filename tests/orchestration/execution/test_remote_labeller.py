"""A sweep's learning cell labelled by a robot (`labels: remote`): the request its learner gets
(`requests.RemoteCell`, typed, as it travels over Ray) opens a labeller on the server the cell
names, under a run name that digests the cell's config but not how the robot is reached — so a
resumed cell asks for its labels under the name they were stored under."""

import hashlib
import json
import pickle
from pathlib import Path

import numpy as np
import pytest

from orchestration.execution.remote_labeller import for_cell
from orchestration.sweep.cells import expand
from orchestration.sweep.config import load_sweep
from orchestration.sweep.work import learn_request


@pytest.fixture
def token(tmp_path: Path) -> Path:
    path = tmp_path / "token"
    path.write_text("a-token-of-forty-characters-0123456789ab\n")
    path.chmod(0o600)
    return path


@pytest.fixture
def pool() -> dict:
    rng = np.random.default_rng(3)
    return {"pool_u": rng.random((12, 3)), "pool_start": rng.random((12, 3)), "pool_push_id": np.arange(100, 112),
            "size_xy": (0.16, 0.21)}


def _learn_cells(*overrides: str) -> list:
    cfg = load_sweep("smoke", ["planning.enabled=false", "learning.physics_baseline=false", *overrides])
    return [c for c in expand(cfg) if c.kind == "learn"]


def _remote(token: Path, url: str = "http://10.0.0.1:8765", *more: str) -> list:
    return _learn_cells("learning.labels=remote", f"learning.remote.token_file={token}", f"learning.remote.url={url}",
                        *more)


def _labeller(cell, pool):
    request = pickle.loads(pickle.dumps(learn_request(cell)))  # as Ray hands it to the learner
    return for_cell(request.remote_cell, pool)


def test_the_run_name_digests_the_cells_config_without_the_robot_settings(token, pool, tmp_path):
    for cell in _remote(token, "http://10.0.0.1:8765", f"learning.remote.journal_dir={tmp_path / 'j'}"):
        labeller = _labeller(cell, pool)
        identity = {k: v for k, v in cell.config.items() if k != "remote"}
        h = hashlib.sha256(json.dumps(identity, sort_keys=True, default=str).encode())
        for key in ("pool_u", "pool_start", "pool_push_id"):
            h.update(np.ascontiguousarray(pool[key]).tobytes())
        spec = cell.spec
        assert labeller.run == f"{spec.object}/{spec.model}-{spec.strategy}/seed{spec.seed}/{h.hexdigest()[:12]}"
        assert labeller.journal.path == tmp_path / "j" / (labeller.run.replace("/", "__") + ".jsonl")


def test_another_robot_address_keeps_the_run_names_and_another_schedule_changes_them(token, pool):
    names = [_labeller(c, pool).run for c in _remote(token)]
    assert len(set(names)) == len(names)  # each cell its own run
    moved = [_labeller(c, pool).run for c in _remote(token, "https://robot.lab:9000", "learning.remote.attempts=7")]
    assert moved == names
    longer = [_labeller(c, pool).run for c in _remote(token, "http://10.0.0.1:8765", "learning.training.epochs=3")]
    assert not set(longer) & set(names)


def test_the_labeller_reaches_the_server_with_the_cells_settings(token, pool):
    (cell, *_) = _remote(token, "http://10.0.0.1:8765", "learning.remote.request_timeout=42",
                         "learning.remote.pushes_per_request=4")
    labeller = _labeller(cell, pool)
    assert labeller.client.url == "http://10.0.0.1:8765"
    assert (labeller.config.request_timeout, labeller.config.pushes_per_request) == (42, 4)
    assert labeller.client.session.headers["Authorization"].endswith("a-token-of-forty-characters-0123456789ab")
    assert labeller.object_name == cell.spec.object


def test_cells_labelled_from_the_pool_or_simulators_send_no_robot(token):
    for labels, live in (("pool", False), ("simulator", True)):
        for cell in _learn_cells(f"learning.labels={labels}", f"learning.remote.token_file={token}"):
            request = learn_request(cell)
            assert request.remote_cell is None and request.live is live and "remote" not in cell.config
