"""The MLflow UI as a researcher uses it, in a real browser (Debian's chromium, headless, driven by
Playwright; no browser download): `activepusher ui` on a sweep's store; find the sweep's
experiment and a child run by name; select two learning runs, compare them, and open the test
SE(2) metric plotted over rounds (step = labelled pushes); the steps are tests/mlflow_ui.py's,
which also takes the README's screenshot from the reproduction's store. SIGINT then stops the
whole server.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from mlflow_ui import CHROMIUM, browser, compare

from orchestration.sweep.config import load_sweep
from orchestration.sweep.driver import run_sweep

pytestmark = pytest.mark.browser


def _skip_reason() -> str | None:
    if CHROMIUM is None:
        return "no chromium installed (Debian: apt-get install chromium; .ci/run does it)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "python package playwright not installed (pip install -e '.[dev]')"
    return None


@pytest.mark.skipif(_skip_reason() is not None, reason=_skip_reason() or "")
def test_compare_two_learning_runs_in_the_mlflow_ui(tmp_path: Path, free_port, port_is_free, server_group,
                                                    wait_healthy) -> None:
    from playwright.sync_api import sync_playwright

    cfg = load_sweep("smoke", [f"data.dir={tmp_path / 'datasets'}", "planning.enabled=false"])
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    s = run_sweep(cfg, backend="local", tracking_uri=uri, results_dir=tmp_path, progress=False, report=False)
    assert s.failed == 0
    runs = ["learn/cracker_box/residual-bait/seed0", "learn/cracker_box/residual-random/seed0"]

    port = free_port()
    url = f"http://127.0.0.1:{port}"
    ui = subprocess.Popen([sys.executable, "-m", "orchestration.cli.main", "ui", "--port", str(port), "--tracking-uri", uri],
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_healthy(url, ui)
        with sync_playwright() as p:
            b, page = browser(p)
            compare(page, url, "smoke", runs, "test_se2", last_step=cfg.learning.sizes()[-1])
            b.close()
        ui.send_signal(signal.SIGINT)  # Ctrl-C: the whole server goes, the port is free again
        assert ui.wait(timeout=30) == 0
        assert port_is_free(port)
    finally:
        if ui.poll() is None:  # a failure above: stop the server's group too, then the command
            server = server_group(ui.pid)
            if server is not None:
                os.killpg(server, signal.SIGKILL)
            ui.kill()
            ui.wait(timeout=30)
