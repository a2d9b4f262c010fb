"""Shared test setup (a headless matplotlib, quiet MLflow) and every helper that more than one
test module uses, as fixtures: test modules never import each other or a helper module, they
name what they need as an argument (one exception: the bad-input tables for the robot and the store
import the main table's fixtures and listing from tests/orchestration/cli/test_bad_inputs.py).
The fixtures return functions (or a small object), so a
test calls them as before; the heavier helpers live in two modules imported only from here, and
only when a test asks for them (most tests never import MLflow):

- `synthetic`, `per_sample_gradients`: push data and the explicit-gradient reference (below);
- `tracker`: a new MLflow store in the test's folder;
- tests/sweep_checks.py: a sweep read back from its MLflow store and checked;
- tests/servers.py: free ports, an `mlflow server` process, what /proc says of its processes.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest

if TYPE_CHECKING:
    import torch
    from torch import nn

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")


# --- models and uncertainty -------------------------------------------------------------------


@dataclass(frozen=True)
class SyntheticPushes:
    """'Reality' = physics with another friction ratio plus noise: what residual learning corrects.
    `synthetic(n, seed)` gives n pushes and their effects on an object of footprint `size_xy`."""

    size_xy: tuple[float, float] = (0.1, 0.2)

    def __call__(self, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
        import torch

        from components import push
        from components.physics import push_physics

        u = push.sample(n, seed)
        y = push_physics(torch.as_tensor(u), self.size_xy, c_ratio=0.03).numpy()
        return u, y + np.random.default_rng(seed).normal(0, 0.002, y.shape)


@pytest.fixture(scope="session")
def synthetic() -> SyntheticPushes:
    return SyntheticPushes()


def _per_sample_gradients(model: nn.Module, x: torch.Tensor) -> torch.Tensor:
    """Explicit ∇θ Σ_j f_j(x_i), one backward pass per input: the textbook reference."""
    import torch

    params = [p for p in model.parameters() if p.requires_grad]
    rows = []
    for xi in x:
        model.zero_grad()
        model(xi[None]).sum().backward()
        rows.append(torch.cat([p.grad.reshape(-1).clone() for p in params]))
    return torch.stack(rows)


@pytest.fixture(scope="session")
def per_sample_gradients() -> Callable[[nn.Module, torch.Tensor], torch.Tensor]:
    return _per_sample_gradients


# --- sweeps read back from MLflow (tests/sweep_checks.py) -------------------------------------


@pytest.fixture(scope="session")
def check_recorded_sweep() -> Callable[..., dict[str, Any]]:
    from sweep_checks import check_recorded_sweep

    return check_recorded_sweep


@pytest.fixture(scope="session")
def check_recorded_sweep_without_report() -> Callable[..., dict[str, Any]]:
    from sweep_checks import check_recorded_sweep_without_report

    return check_recorded_sweep_without_report


@pytest.fixture(scope="session")
def live_runs() -> Callable[..., list[Any]]:
    from sweep_checks import live_runs

    return live_runs


@pytest.fixture(scope="session")
def labelled_indices() -> Callable[..., dict[str, list[int]]]:
    from sweep_checks import labelled_indices

    return labelled_indices


@pytest.fixture(scope="session")
def reference_learning() -> Callable[..., dict[str, list[dict[str, Any]]]]:
    from sweep_checks import reference_learning

    return reference_learning


# --- servers and processes (tests/servers.py) -------------------------------------------------


@pytest.fixture(scope="session")
def free_port() -> Callable[[], int]:
    from servers import free_port

    return free_port


@pytest.fixture(scope="session")
def wait_healthy() -> Callable[..., None]:
    from servers import wait_healthy

    return wait_healthy


@pytest.fixture(scope="session")
def mlflow_server() -> Callable[..., Any]:
    """`with mlflow_server(folder) as server:` an `mlflow server` process, stopped on exit."""
    from servers import mlflow_server

    return mlflow_server


@pytest.fixture(scope="session")
def mlflow_server_process() -> type:
    """The class behind `mlflow_server`, for tests that stop and restart the server themselves."""
    from servers import MlflowServer

    return MlflowServer


@pytest.fixture(scope="session")
def port_is_free() -> Callable[[int], bool]:
    from servers import port_is_free

    return port_is_free


@pytest.fixture(scope="session")
def server_group() -> Callable[[int], int | None]:
    from servers import server_group

    return server_group


@pytest.fixture(scope="session")
def alive_in_group() -> Callable[[int], list[int]]:
    from servers import alive_in_group

    return alive_in_group


@pytest.fixture(scope="session")
def listening() -> Callable[[int], set[tuple[str, int, str]]]:
    from servers import listening

    return listening


@pytest.fixture(scope="session")
def is_loopback() -> Callable[[str], bool]:
    from servers import is_loopback

    return is_loopback


@pytest.fixture()
def tracker(tmp_path: Path) -> Any:
    """A new MLflow store (sqlite) in the test's folder, checked to answer."""
    from orchestration.store import tracking as tr

    t = tr.Tracker(f"sqlite:///{tmp_path / 'mlflow.db'}")
    t.check()
    return t


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """With two pytest workers (`make test` runs `pytest -n 2 --dist loadgroup`), the tests that
    start Ray (marked `ray`) run one after another on one worker: each sizes its Ray to the
    machine's CPUs, and two at once would each find the other's actors holding them."""
    for item in items:
        if item.get_closest_marker("ray"):
            item.add_marker(pytest.mark.xdist_group("ray"))
