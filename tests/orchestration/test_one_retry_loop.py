"""Every pause of the sweep's work waits in one place: `restart.Retries`, whose clock and sleep
are injected (the scheduler's clock in a sweep, a fake one in tests). A `time.sleep` anywhere else
in the execution or sweep layers would be a second wait-and-retry loop that no policy or test clock
governs, so the source is read for one."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2] / "orchestration"
THE_LOOP = ROOT / "execution" / "restart.py"


def _sleep_calls(path: Path) -> list[int]:
    """Lines of `time.sleep(...)` / `sleep(...)`-from-time calls in a module."""
    tree = ast.parse(path.read_text())
    from_time = {a.asname or a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module == "time"
                 for a in n.names if a.name == "sleep"}
    lines = []
    for n in ast.walk(tree):
        if not isinstance(n, ast.Call):
            continue
        f = n.func
        if (isinstance(f, ast.Attribute) and f.attr == "sleep" and isinstance(f.value, ast.Name)
                and f.value.id == "time") or (isinstance(f, ast.Name) and f.id in from_time):
            lines.append(n.lineno)
    return lines


def test_the_reader_finds_a_sleep_call(tmp_path: Path) -> None:
    f = tmp_path / "m.py"
    f.write_text("import time\nfrom time import sleep as nap\ntime.sleep(1)\nnap(2)\nx = time.sleep\n")
    assert _sleep_calls(f) == [3, 4]  # a reference (a default argument) is not a wait


def test_only_the_retry_loop_sleeps_in_execution_and_sweep() -> None:
    found = {str(p.relative_to(ROOT)): lines for layer in ("execution", "sweep")
             for p in sorted((ROOT / layer).rglob("*.py")) if p != THE_LOOP and (lines := _sleep_calls(p))}
    assert found == {}
    assert _sleep_calls(THE_LOOP) == []  # it sleeps through its injected `sleep`, time.sleep only by default
