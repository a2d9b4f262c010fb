"""The tracking server goes away mid-sweep and comes back: the sweep stops saying what happened,
results computed before are kept on disk, and the next run records them without computing
them again; every cell ends FINISHED exactly once."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from orchestration.store import tracking as tr
from orchestration.sweep.config import load_sweep
from orchestration.sweep.driver import run_sweep


def test_server_lost_mid_sweep_then_back(tmp_path: Path, monkeypatch, check_recorded_sweep,
                                         mlflow_server_process) -> None:
    # fail fast instead of MLflow's default retries (minutes), so the loss shows within seconds
    monkeypatch.setenv("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "0")
    monkeypatch.setenv("MLFLOW_HTTP_REQUEST_TIMEOUT", "5")
    cfg = load_sweep("smoke", [f"data.dir={tmp_path / 'datasets'}"])
    server = mlflow_server_process(tmp_path / "server").start()
    lost_at: list[str] = []

    def crash_server(event, cell, rt, actor):
        if event == "start" and cell.kind == "plan" and not lost_at:
            server.stop(grace_s=0)  # SIGKILL: a crash, not a shutdown
            lost_at.append(cell.key)

    try:
        with pytest.raises(tr.TrackingLostError) as err:
            run_sweep(cfg, backend="local", tracking_uri=server.url, results_dir=tmp_path, progress=False,
                      hook=crash_server)
        msg = str(err.value)
        assert server.url in msg and "stopped answering" in msg and "without computing them again" in msg
        cell = lost_at[0]
        stored = tmp_path / "sweeps" / "smoke" / cell.replace("/", "__") / "result.json"
        assert stored.is_file(), "the cell computed while the server was gone is kept on disk"
        before = json.loads(stored.read_text())

        server.start()  # same port, same store
        started: list[str] = []
        s = run_sweep(cfg, backend="local", tracking_uri=server.url, results_dir=tmp_path, progress=False,
                      hook=lambda e, c, rt, a: started.append(c.key) if e == "start" else None)
        assert s.failed == 0 and s.done + s.skipped == s.total
        assert cell not in started, "the stored result is recorded, not computed again"
        runs = check_recorded_sweep(server.url, cfg)  # one FINISHED run per cell, nothing lost
        for k, v in before["metrics"].items():
            if math.isnan(v):  # a NaN score (e.g. tracking error when SST found no exact plan in time) is never logged
                assert k not in runs[cell].data.metrics
            else:
                assert runs[cell].data.metrics[k] == pytest.approx(v)
    finally:
        server.stop()
