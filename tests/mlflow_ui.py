"""The MLflow UI as a researcher uses it, driven in Debian's chromium (headless, by Playwright): open
a sweep's experiment, find two child runs by the names that say their cells, compare them and open
one metric over rounds (step = labelled pushes).

The browser test runs these steps on the smoke sweep's store. Run as a script on any store, they
take the README's screenshot (the reproduction's MLP-random against residual-BAIT):

    python tests/mlflow_ui.py --tracking-uri sqlite:///results/mlflow.db --experiment reproduce \\
        --runs learn/banana/mlp-random/seed0 learn/banana/residual-bait/seed0 --out docs/mlflow-compare.png
"""

from __future__ import annotations

import argparse
import json
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

CHROMIUM = next((p for p in (shutil.which("chromium"), shutil.which("chromium-browser"), "/usr/bin/chromium")
                 if p and Path(p).is_file()), None)


def compare(page: Any, url: str, experiment: str, runs: list[str], metric: str = "test_se2",
            last_step: int | None = None) -> None:
    """Open `experiment`, select `runs` (children of the sweep's parent run), compare them and open
    `metric` over steps; each step fails (Playwright's timeout) when the UI does not show it."""
    from playwright.sync_api import expect

    page.goto(url + "/#/experiments")
    page.get_by_text("Model training", exact=True).first.click()  # MLflow 3's non-GenAI view
    page.get_by_role("link", name=experiment, exact=True).first.click()  # the sweep's experiment
    page.wait_for_url("**/experiments/*/runs**")
    parent = page.locator("[role=row]", has_text=experiment).first
    parent.locator("button[data-component-id*=runnamecellrenderer]").first.click()  # show its cells
    for name in runs:  # child runs, found by the names that say the cell
        row = page.locator("[role=row]", has_text=name).first
        expect(row).to_be_visible()
        row.get_by_role("checkbox").first.check()
    page.get_by_role("button", name="Compare").first.click()
    page.wait_for_url("**/compare-runs**")
    expect(page.get_by_text(f"Comparing {len(runs)} Runs")).to_be_visible(timeout=30_000)  # a loaded machine renders slowly
    page.get_by_role("link", name=metric, exact=True).first.click()  # the metric over rounds
    page.wait_for_url("**/metric?**")
    if json.loads(_query(page.url, "metric")) != metric:
        raise AssertionError(f"the metric page shows {_query(page.url, 'metric')}, not {metric}")
    expect(page.get_by_text("Step", exact=True).first).to_be_visible()  # x axis: labelled pushes
    for name in runs:
        expect(page.get_by_text(f"{name} ({metric})")).to_be_visible()  # one curve per run
    if last_step is not None:
        expect(page.get_by_text(f"(step={last_step})").first).to_be_visible()  # the last round's point


def screenshot(page: Any, out: Path) -> None:
    """The page as the README shows it: the assistant panel closed, the chart laid out again over
    the freed width, saved as a small palette PNG."""
    close = page.get_by_role("button", name="Close")
    if close.count():  # MLflow's assistant side panel: not part of the comparison
        close.first.click()
    for width in (1599, 1600):  # a resize re-lays the chart out over the freed width
        page.set_viewport_size({"width": width, "height": 620})
        page.wait_for_timeout(2500)  # a loaded machine lays the chart out slowly
    page.screenshot(path=str(out))
    from PIL import Image

    Image.open(out).convert("RGB").quantize(colors=256, method=Image.Quantize.FASTOCTREE).save(out, optimize=True)


def browser(p: Any) -> Any:
    """A page in headless chromium, sized as the README's image."""
    b = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox", "--disable-gpu"])
    page = b.new_page(viewport={"width": 1400, "height": 600})
    page.set_default_timeout(30_000)
    return b, page


def _query(url: str, key: str) -> str:
    from urllib.parse import parse_qs, unquote, urlparse

    frag = urlparse(url).fragment
    return parse_qs(unquote(frag.split("?", 1)[1]))[key][0]


def main() -> int:
    ap = argparse.ArgumentParser(description="Screenshot two runs compared in the MLflow UI (`activepusher ui`).")
    ap.add_argument("--tracking-uri", required=True)
    ap.add_argument("--experiment", required=True)
    ap.add_argument("--runs", nargs=2, required=True)
    ap.add_argument("--metric", default="test_se2")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--port", type=int, default=5077)
    a = ap.parse_args()
    if CHROMIUM is None:
        print("no chromium installed (Debian: apt-get install chromium)", file=sys.stderr)
        return 2
    # run as a script, tests/ comes first on the path, and its orchestration/ is not the package
    here = Path(__file__).resolve().parent
    sys.path[:] = [str(here.parent), *(p for p in sys.path if Path(p or ".").resolve() != here), str(here)]
    from playwright.sync_api import sync_playwright
    from servers import wait_healthy

    url = f"http://127.0.0.1:{a.port}"
    ui = subprocess.Popen([sys.executable, "-m", "orchestration.cli.main", "ui", "--port", str(a.port),
                           "--tracking-uri", a.tracking_uri], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_healthy(url, ui)
        with sync_playwright() as p:
            b, page = browser(p)
            compare(page, url, a.experiment, list(a.runs), a.metric)
            screenshot(page, a.out)
            b.close()
    finally:
        ui.send_signal(signal.SIGINT)
        ui.wait(timeout=30)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
