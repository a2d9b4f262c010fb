"""A command asked to stop (SIGTERM from `kill`, a job scheduler or `timeout`, as Ctrl-C) stops in
one line with the documented exit status (`activepusher --help`: 143, 130 for Ctrl-C); a sweep's
local Ray and every process it started are gone, and the same command resumes the sweep."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import psutil
import pytest

from orchestration.cli.signals import Stopped, stop_on_signals


def test_a_signal_raises_stopped_in_the_block_and_the_handlers_are_put_back() -> None:
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    with pytest.raises(Stopped) as stop, stop_on_signals():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler raises in this thread before the sleep is over
    assert stop.value.signum == signal.SIGTERM and stop.value.exit_status == 143
    assert isinstance(stop.value, KeyboardInterrupt)  # whatever cleans up after Ctrl-C cleans up after it
    assert {s: signal.getsignal(s) for s in before} == before


def test_a_second_signal_while_unwinding_ends_the_process_at_once() -> None:
    script = textwrap.dedent("""
        import os, signal, time
        from orchestration.cli.signals import Stopped, stop_on_signals
        with stop_on_signals():
            try:
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(5)
            except Stopped:  # unwinding, and it hangs: the second signal must not wait for it
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(60)
        """)
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=120)
    assert proc.returncode == -signal.SIGTERM, proc.stderr.decode()[-2000:]
    assert time.monotonic() - t0 < 50  # killed by the second signal, not at the end of the sleep


@pytest.mark.ray
def test_sigterm_stops_a_ray_sweep_in_one_line_with_nothing_left_running_and_it_resumes(
        tmp_path: Path, check_recorded_sweep_without_report) -> None:
    """SIGTERM to `activepusher sweep` (a local Ray) while a learning cell runs: before, Ray's
    handler printed its C++ stack dump per process and exited 15. Now: exit 143, one line on
    stderr after the signal, no traceback or dump, every process of the sweep's tree (raylet,
    gcs_server, the workers) gone; the same command then finishes the sweep, recorded whole,
    without collecting the dataset again."""
    from mlflow import MlflowClient

    from orchestration.store import tracking as tr
    from orchestration.sweep.config import load_sweep
    from orchestration.sweep.progress import LOG_EVERY_ENV

    sets = [f"data.dir={tmp_path / 'datasets'}", "planning.enabled=false", "learning.strategies=[random]"]
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    args = ["sweep", "smoke", "--backend", "ray", "--tracking-uri", uri, "--results-dir", str(tmp_path), "--no-report",
            *(a for s in sets for a in ("--set", s))]
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"} | {LOG_EVERY_ENV: "0"}
    # the same command, whose driver waits once round 1 of the learning cell is on disk: the signal
    # lands then, with Ray and its workers running, whatever the speed of the machine
    marker = tmp_path / "round1-recorded"
    wait_after_round_1 = textwrap.dedent(f"""
        import sys, time
        from pathlib import Path
        from orchestration.cli.main import main
        from orchestration.store.cell_records import CellRecords
        write = CellRecords.write_rounds
        def write_then_wait(self, cell, records):
            write(self, cell, records)
            if any(r.round == 1 for r in records) and not Path({str(marker)!r}).exists():
                Path({str(marker)!r}).write_text("")
                time.sleep(600)
        CellRecords.write_rounds = write_then_wait
        sys.exit(main(sys.argv[1:]))
        """)
    err = tmp_path / "stderr.txt"
    with err.open("wb") as err_file:
        proc = subprocess.Popen([sys.executable, "-c", wait_after_round_1, *args], stdout=subprocess.DEVNULL,
                                stderr=err_file, env=env)
        deadline = time.time() + 300
        while not marker.exists():
            assert proc.poll() is None, err.read_text()[-3000:]
            assert time.time() < deadline, err.read_text()[-3000:]
            time.sleep(0.05)
        tree = psutil.Process(proc.pid).children(recursive=True)
        assert {"raylet", "gcs_server"} <= {p.name() for p in tree}, [p.name() for p in tree]
        before = err.read_text()
        proc.send_signal(signal.SIGTERM)
        status = proc.wait(timeout=180)
    text = err.read_text()
    after = text[len(before):]
    assert status == 143, text[-3000:]
    assert after.splitlines() == ["activepusher sweep: stopped by SIGTERM; finished work is kept on disk"], after
    assert "SIGTERM received" not in text and "Traceback" not in text, text[-3000:]
    _, alive = psutil.wait_procs(tree, timeout=30)
    assert not alive, f"left running: {[(p.pid, p.name()) for p in alive]}"
    client = MlflowClient(uri)
    (parent,) = client.search_runs([client.get_experiment_by_name("smoke").experiment_id],
                                   filter_string=f"tags.`{tr.TAG_ROLE}` = 'sweep'")
    assert parent.info.status == "KILLED"  # closed as stopped, not left RUNNING

    again = subprocess.run([sys.executable, "-m", "orchestration.cli.main", *args], capture_output=True, text=True,
                           env=env, timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "started data/" not in again.stderr, again.stderr  # the dataset is not collected again
    assert " 0 already finished" not in again.stdout, again.stdout
    check_recorded_sweep_without_report(uri, load_sweep("smoke", sets))
