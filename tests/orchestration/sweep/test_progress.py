"""The progress line: how often it writes in a log (`ACTIVEPUSHER_LOG_EVERY_S`, refused when it is
not a number of seconds) and what it says of a learning cell's rounds (read from the cell's spec)."""

from __future__ import annotations

import io

import pytest

from components.records import RoundRecord
from orchestration.store.listener import Rounds
from orchestration.sweep import progress
from orchestration.sweep.cells import LearnSpec, expand
from orchestration.sweep.config import load_sweep
from orchestration.sweep.scheduler import Scheduler


@pytest.mark.parametrize("value", ["abc", "-1", "nan", "inf", "-inf", "1e400", "30s", "0x10"])
def test_a_log_interval_that_is_not_seconds_is_refused_naming_the_variable_and_value(monkeypatch, value) -> None:
    monkeypatch.setenv(progress.LOG_EVERY_ENV, value)
    with pytest.raises(progress.LogEveryError) as e:
        progress.log_every()
    assert progress.LOG_EVERY_ENV in str(e.value) and repr(value) in str(e.value)
    assert len(str(e.value).splitlines()) == 1


@pytest.mark.parametrize("value, seconds", [(None, progress.LOG_EVERY_S), ("", progress.LOG_EVERY_S),
                                            ("0", 0.0), ("2.5", 2.5), (" 7 ", 7.0)])
def test_a_log_interval_in_seconds_is_used_and_unset_or_empty_is_the_default(monkeypatch, value, seconds) -> None:
    if value is None:
        monkeypatch.delenv(progress.LOG_EVERY_ENV, raising=False)
    else:
        monkeypatch.setenv(progress.LOG_EVERY_ENV, value)
    assert progress.log_every() == seconds


def test_a_learning_round_is_shown_against_the_rounds_its_spec_runs(monkeypatch) -> None:
    monkeypatch.setenv(progress.LOG_EVERY_ENV, "0")  # every progress line, so the round's is written
    cells = {c.key: c for c in expand(load_sweep("smoke", ["learning.rounds=7"]))}
    key = next(k for k, c in cells.items() if isinstance(c.spec, LearnSpec))
    stream = io.StringIO()  # not a terminal: plain lines
    line = progress.ProgressLine(Scheduler({k: c.deps for k, c in cells.items()}), cells, "sweep smoke",
                                 stream=stream)
    rec = RoundRecord(round=3, n_labelled=4, n_failed=0, test_se2=0.1, test_position=0.1, test_rotation=0.1,
                      chosen=[], chosen_effects=[], labelled=[])
    line.on_round(key, Rounds([rec]))
    assert f"{key} round 3/7" in stream.getvalue(), stream.getvalue()
