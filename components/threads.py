"""Intra-op thread count for a block of torch work: our models are small, and on a shared CPU
torch's default thread pool costs more than it gives (see `torch_threads`)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch


@contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run torch on `n` intra-op threads inside the block (0: leave as is), then the caller's
    setting again. Our models are ~10k parameters: their ops are small, so intra-op threads gain
    little, while on a shared CPU every op's barrier can cost a scheduler slice when a sibling
    thread is descheduled (measured on this 2-core host: fits 70× slower under load, planner
    batches 50–100×, the NTK posterior of 10,000 candidates 8× at load 3.6)."""
    old = torch.get_num_threads()
    if n and n != old:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        if torch.get_num_threads() != old:
            torch.set_num_threads(old)
