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

from components.errors import UserError
from orchestration.execution.remote_labeller import JournalEntry, LabelJournal, for_cell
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


def _entry(push_id: int, attempt: int, verdict: str, **more) -> JournalEntry:
    fields = {"status": "ok", "start": [0.1, -0.2, 0.3], "end": [0.15, None, 1e-17], "reason": "", "u": [2.0, 0.01, 0.05],
              "replayed": False, **more}
    return JournalEntry(push_id=push_id, attempt=attempt, verdict=verdict, **fields)


def test_a_journal_read_again_settles_what_it_settled_and_counts_the_tries(tmp_path):
    path = tmp_path / "run.jsonl"
    journal = LabelJournal(path)
    for e in (_entry(7, 0, "refused", status="invalid_measurement", reason="jumped"), _entry(7, 1, "accepted"),
              _entry(9, 0, "failed", status="fell_off", start=None, end=None, replayed=True), _entry(11, 0, "refused")):
        journal.append(e)
    lines = path.read_text().splitlines()
    assert list(json.loads(lines[0])) == ["push_id", "attempt", "verdict", "status", "start", "end", "reason", "u",
                                          "replayed"]  # the keys journals on disk hold, in their order
    assert json.loads(lines[1])["end"] == [0.15, None, 1e-17]
    again = LabelJournal(path)
    assert again.final == journal.final and set(again.final) == {7, 9}
    assert again.final[7].verdict == "accepted" and again.final[9].status == "fell_off"
    assert again.tries == journal.tries == {7: 2, 9: 1, 11: 1}


def test_a_journal_line_cut_short_is_ignored_and_a_damaged_one_named(tmp_path):
    path = tmp_path / "run.jsonl"
    LabelJournal(path).append(_entry(3, 0, "accepted"))
    whole = path.read_text()
    path.write_text(whole + whole[: len(whole) // 2])  # a crash mid-write: its push is asked again
    assert set(LabelJournal(path).final) == {3}
    path.write_text(whole + json.dumps({"push_id": 4, "attempt": 0, "verdict": "maybe"}) + "\n")
    with pytest.raises(UserError) as e:
        LabelJournal(path)
    assert str(e.value).startswith(f"label journal {path}, line 2: not a journal entry") and "\n" not in str(e.value)
