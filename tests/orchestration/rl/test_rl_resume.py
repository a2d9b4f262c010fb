"""`activepusher rl train` killed with SIGKILL mid-training and run again continues from its
checkpoint: it ends exactly where an uninterrupted run ends (same replay buffer, same networks,
same curve), so no interaction was lost or repeated."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import torch
from rl_checks import kill_mid_training

from components.rl.training import CHECKPOINT

TINY = ["hidden=[16]", "encoder=[8,16]", "batch_size=8", "eval_problems=2", "eval_every=30", "max_pushes=3",
        "checkpoint_every=4", "learning_starts=8", "updates_per_interaction=1"]
N = 60


def _command(out: Path) -> list[str]:
    args = [sys.executable, "-m", "orchestration.cli.main", "rl", "train", "--task", "push_to_region",
            "--interactions", str(N), "--out", str(out), "--backend", "local", "--no-tracking"]
    for s in TINY:
        args += ["--set", s]
    return args




def test_sigkill_mid_training_then_rerun_ends_as_an_uninterrupted_run(tmp_path: Path) -> None:
    killed, whole = tmp_path / "killed", tmp_path / "whole"
    at_kill = kill_mid_training(_command(killed), killed / CHECKPOINT, at_least=12, timeout_s=240)
    assert 12 <= at_kill < N

    for out in (killed, whole):
        done = subprocess.run(_command(out), capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-2000:]

    a = torch.load(killed / CHECKPOINT, weights_only=False)
    b = torch.load(whole / CHECKPOINT, weights_only=False)
    assert a["interactions"] == b["interactions"] == N
    n = a["buffer"].size()
    assert n == b["buffer"].size() == N // 2  # two parallel episodes: one row of two per round
    for name in ("observations", "next_observations", "actions", "rewards", "dones"):
        np.testing.assert_array_equal(getattr(a["buffer"], name)[:n], getattr(b["buffer"], name)[:n])
    assert a["agent"]["updates"] == b["agent"]["updates"] > 0
    for key, value in a["agent"]["actor"].items():
        torch.testing.assert_close(value, b["agent"]["actor"][key], rtol=0, atol=0)
    assert (killed / "curve.csv").read_text() == (whole / "curve.csv").read_text()
    rows = (killed / "curve.csv").read_text().splitlines()
    assert rows[0] == "task,seed,interactions,success,n_problems"
    assert [r.split(",")[2] for r in rows[1:]] == ["0", "30", "60"]  # each evaluation once
