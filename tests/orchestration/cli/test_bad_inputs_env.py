"""The bad-input table's rows for the environment: `ACTIVEPUSHER_LOG_EVERY_S` (seconds between
progress lines in a log) that is not a finite number of seconds >= 0 is refused by the commands
that read it (`sweep`, `--dry-run` too, and `collect`) as any bad flag is: exit 2, one line naming
the variable and its value, no traceback, nothing written. Unset or empty is the default."""

from __future__ import annotations

import pytest
from test_bad_inputs import _refused, files, workdir  # noqa: F401 - the table's fixtures, used by name

from orchestration.cli.main import main
from orchestration.sweep.progress import LOG_EVERY_ENV

SWEEP = ["sweep", "smoke", "--backend", "local", "--set", "data.dir={w}/data", "--results-dir", "{w}/res"]
COMMANDS = {"sweep": SWEEP, "sweep-dry-run": [*SWEEP, "--dry-run"],
            "collect": ["collect", "--object", "cracker_box", "--n", "5", "--backend", "local", "--out", "{w}/c.parquet"]}
VALUES = ["abc", "-1", "nan", "inf", "1e400"]
ROWS = [pytest.param(argv, value, id=f"{name}-{value}") for name, argv in COMMANDS.items() for value in VALUES]


@pytest.mark.parametrize("argv, value", ROWS)
def test_a_log_interval_that_is_not_seconds_is_one_line_exit_2_and_writes_nothing(
        files, workdir, capsys, monkeypatch, argv, value) -> None:  # noqa: F811
    monkeypatch.setenv(LOG_EVERY_ENV, value)
    _refused([a.format(d=files, w=workdir) for a in argv], [LOG_EVERY_ENV, repr(value)], (files, workdir), capsys)


def test_an_empty_log_interval_is_the_default(workdir, capsys, monkeypatch) -> None:  # noqa: F811
    """`VAR= activepusher ...` (a job template that leaves it blank) means unset, as in the shell."""
    monkeypatch.setenv(LOG_EVERY_ENV, "")
    assert main([a.format(w=workdir) for a in [*SWEEP, "--dry-run"]]) == 0
    assert "sweep smoke: 6 cells" in capsys.readouterr().out
