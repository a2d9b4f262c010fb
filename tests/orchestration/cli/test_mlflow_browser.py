"""The MLflow UI as a researcher uses it, in a real browser (Debian's chromium, headless, driven by
Playwright; no browser download): `activepusher ui` on a sweep's store; find the sweep's
experiment and a child run by name; select two learning runs, compare them, and open the test
SE(2) metric plotted over rounds (step = labelled pushes). SIGINT then stops the whole server.

Set ACTIVEPUSHER_SCREENSHOT=docs/mlflow-compare.png to save the comparison (the README's image).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from orchestration.sweep.config import load_sweep
from orchestration.sweep.driver import run_sweep

pytestmark = pytest.mark.browser

CHROMIUM = next((p for p in (shutil.which("chromium"), shutil.which("chromium-browser"), "/usr/bin/chromium")
                 if p and Path(p).is_file()), None)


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
    from playwright.sync_api import expect, sync_playwright

    cfg = load_sweep("smoke", [f"data.dir={tmp_path / 'datasets'}", "planning.enabled=false"])
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    s = run_sweep(cfg, backend="local", tracking_uri=uri, results_dir=tmp_path, progress=False, report=False)
    assert s.failed == 0
    sizes = cfg.learning.sizes()
    runs = ["learn/cracker_box/residual-bait/seed0", "learn/cracker_box/residual-random/seed0"]

    port = free_port()
    url = f"http://127.0.0.1:{port}"
    ui = subprocess.Popen([sys.executable, "-m", "orchestration.cli.main", "ui", "--port", str(port), "--tracking-uri", uri],
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_healthy(url, ui)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox", "--disable-gpu"])
            page = browser.new_page(viewport={"width": 1400, "height": 600})
            page.set_default_timeout(30_000)
            page.goto(url + "/#/experiments")
            page.get_by_text("Model training", exact=True).first.click()  # MLflow 3's non-GenAI view
            page.get_by_role("link", name="smoke", exact=True).first.click()  # the sweep's experiment
            page.wait_for_url("**/experiments/*/runs**")
            parent = page.locator("[role=row]", has_text="smoke").first
            parent.locator("button[data-component-id*=runnamecellrenderer]").first.click()  # show its cells
            for name in runs:  # child runs, found by the names that say the cell
                row = page.locator("[role=row]", has_text=name).first
                expect(row).to_be_visible()
                row.get_by_role("checkbox").first.check()
            page.get_by_role("button", name="Compare").first.click()
            page.wait_for_url("**/compare-runs**")
            expect(page.get_by_text("Comparing 2 Runs")).to_be_visible(timeout=30_000)  # a loaded machine renders slowly
            page.get_by_role("link", name="test_se2", exact=True).first.click()  # the metric over rounds
            page.wait_for_url("**/metric?**")
            assert json.loads(_query(page.url, "metric")) == "test_se2"
            expect(page.get_by_text("Step", exact=True).first).to_be_visible()  # x axis: labelled pushes
            for name in runs:
                expect(page.get_by_text(f"{name} (test_se2)")).to_be_visible()  # one curve per run
            expect(page.get_by_text(f"(step={sizes[-1]})").first).to_be_visible()  # the last round's point
            shot = os.environ.get("ACTIVEPUSHER_SCREENSHOT")
            if shot:
                close = page.get_by_role("button", name="Close")
                if close.count():  # MLflow's assistant side panel: not part of the comparison
                    close.first.click()
                for width in (1401, 1400):  # a resize re-lays the chart out over the freed width
                    page.set_viewport_size({"width": width, "height": 600})
                    page.wait_for_timeout(1000)
                page.screenshot(path=shot)
                _shrink_png(Path(shot))
            browser.close()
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


def _query(url: str, key: str) -> str:
    from urllib.parse import parse_qs, unquote, urlparse

    frag = urlparse(url).fragment
    return parse_qs(unquote(frag.split("?", 1)[1]))[key][0]


def _shrink_png(path: Path) -> None:
    """A small image for the repository: a 256-colour palette PNG (the UI is flat colours)."""
    from PIL import Image

    Image.open(path).convert("RGB").quantize(colors=256, method=Image.Quantize.FASTOCTREE).save(path, optimize=True)
