"""What the HACMan resume tests share: a training process SIGKILLed once its checkpoint shows
learning has started, and how many interactions that checkpoint holds."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import torch


def interactions(path: Path) -> int:
    """The interactions a checkpoint holds; -1 while it is missing or half written."""
    try:
        return int(torch.load(path, weights_only=False)["interactions"])
    except (FileNotFoundError, EOFError, RuntimeError):
        return -1


def kill_mid_training(cmd: list[str], checkpoint: Path, at_least: int, timeout_s: float) -> int:
    """Start `cmd`, SIGKILL it once `checkpoint` holds `at_least` interactions (well inside the
    training: learning has started), and return what the checkpoint then holds."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + timeout_s
    while interactions(checkpoint) < at_least:
        assert proc.poll() is None, "the training ended before it could be killed"
        assert time.monotonic() < deadline
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    return interactions(checkpoint)
