"""What the planner needs from a push model, behind one small interface: batched effects
ΔT of canonical pushes and, for active sampling, their posterior variance.

Both are called with thousands of pushes at once (the control cache), never per propagation.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Callable
from typing import TYPE_CHECKING, Literal

import numpy as np
import torch

from components.errors import UserError
from components.learning.uncertainty import SIGMA
from components.physics import C_RATIO, push_physics
from components.threads import torch_threads

if TYPE_CHECKING:  # for the annotations: `uncertainty_model` looks the class up when it builds one
    from components.learning.uncertainty import UncertaintyModel

VARIANCE_CHUNK = 4096  # query pushes per posterior-variance call: bounds the NTK features' memory
MODEL_THREADS = 1  # torch threads during planner model calls (see `components.learning.models.torch_threads`)


class PlanningModelError(UserError):
    """A model that cannot serve the planning asked of it (wrong object, no uncertainty, …): the
    user picks another model or sampler. Not a ConfigError, so no catch meant for a bad config
    (or for an unplannable start) swallows it."""


class Predictor:
    """Effects (N, 3) and optional posterior variance (N,) of canonical pushes (N, 3), numpy in and out."""

    def __init__(
        self,
        effects: Callable[[np.ndarray], np.ndarray],
        variance: Callable[[np.ndarray], np.ndarray] | None = None,
        name: str = "model",
        threads: int = MODEL_THREADS,
        rank: Callable[[np.ndarray], np.ndarray] | None = None,
        pick: Callable[[np.ndarray, int], tuple[np.ndarray, np.ndarray]] | None = None,
    ):
        self._effects = effects
        self._variance = variance
        self._rank = rank  # a cheaper variance that only has to order candidates (active sampling)
        self._pick = pick  # `lowest_variance` in one pass over the candidates (see there)
        self.name = name
        self.threads = threads

    @property
    def has_variance(self) -> bool:
        return self._variance is not None

    def effects(self, u: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=np.float64).reshape(-1, 3)
        if not len(u):
            return np.zeros((0, 3))
        with torch_threads(self.threads):
            return np.asarray(self._effects(u), dtype=np.float64).reshape(-1, 3)

    def variance(self, u: np.ndarray) -> np.ndarray:
        if self._variance is None:
            raise PlanningModelError(
                f"{self.name} has no posterior variance: active sampling needs a learned model and its training pushes"
            )
        u = np.asarray(u, dtype=np.float64).reshape(-1, 3)
        with torch_threads(self.threads):
            parts = [np.asarray(self._variance(u[i : i + VARIANCE_CHUNK]), dtype=np.float64).reshape(-1)
                     for i in range(0, len(u), VARIANCE_CHUNK)]
        return np.concatenate(parts) if parts else np.zeros(0)

    def rank_variance(self, u: np.ndarray) -> np.ndarray:
        """Variances good enough to rank candidates by (active sampling picks the lowest of b):
        the `rank` function if there is one, else the variance itself."""
        if self._rank is None:
            return self.variance(u)
        u = np.asarray(u, dtype=np.float64).reshape(-1, 3)
        with torch_threads(self.threads):
            return np.asarray(self._rank(u), dtype=np.float64).reshape(-1) if len(u) else np.zeros(0)

    def lowest_variance(self, u: np.ndarray, b: int) -> tuple[np.ndarray, np.ndarray]:
        """For candidates u (n·b, 3) in n groups of b consecutive rows: the row of each group's
        lowest `rank_variance` (n,) and the effects of those rows (n, 3) — the active sampler's
        step. A learned predictor does it in one pass (`pick`): the candidates' encoding and
        physics, which the variance needs anyway, also give the chosen rows' effects, so the
        physics (~100 small tensor ops, ~1.5 ms a call whatever the batch) runs once, not twice."""
        u = np.asarray(u, dtype=np.float64).reshape(-1, 3)
        if len(u) % b:
            raise ValueError(f"{len(u)} candidates do not split into groups of {b}")
        if self._pick is not None and len(u):
            with torch_threads(self.threads):
                rows, eff = self._pick(u, b)
            return np.asarray(rows, dtype=np.int64), np.asarray(eff, dtype=np.float64).reshape(-1, 3)
        var = self.rank_variance(u).reshape(-1, b)
        rows = np.arange(len(var)) * b + var.argmin(axis=1)
        return rows, self.effects(u[rows])


def physics_predictor(size_xy: tuple[float, float], c_ratio: float = C_RATIO) -> Predictor:
    """The analytical (Lynch) model as a planner model; it has no posterior variance."""

    def effects(u: np.ndarray) -> np.ndarray:
        return push_physics(torch.as_tensor(u, dtype=torch.float64), size_xy, c_ratio=c_ratio).numpy()

    return Predictor(effects, None, name="physics")


# (model class, size, weights and training pushes, σ, precision) → its posterior
_UNCERTAINTY: OrderedDict[tuple[object, ...], UncertaintyModel] = OrderedDict()
_UNCERTAINTY_KEEP = 8


def _fingerprint(*arrays: np.ndarray) -> str:
    h = hashlib.blake2b(digest_size=16)
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def uncertainty_model(model: torch.nn.Module, train_u: np.ndarray, sigma: float,
                      precision: Literal["float64", "float32"] = "float64") -> UncertaintyModel:
    """The GP posterior of `model` given `train_u`, built once per (weights, training set, σ,
    precision) in this process and reused: a planning worker serves many problems and cells with
    the same checkpoint, and conditioning (factors, Cholesky) need not be redone for each."""
    from components.learning.uncertainty import UncertaintyModel

    weights = [p.detach().cpu().numpy() for p in model.parameters()]
    key = (type(model).__name__, getattr(model, "size_xy", None), _fingerprint(*weights, train_u), float(sigma), precision)
    um = _UNCERTAINTY.get(key)
    if um is None:
        um = UncertaintyModel(model, train_u, sigma, precision=precision)
        _UNCERTAINTY[key] = um
        while len(_UNCERTAINTY) > _UNCERTAINTY_KEEP:
            _UNCERTAINTY.popitem(last=False)
    else:
        _UNCERTAINTY.move_to_end(key)
    return um


def learned_predictor(model: torch.nn.Module, train_u: np.ndarray | None = None, sigma: float = SIGMA) -> Predictor:
    """A model from `components.learning.models` as a planner model. With its training pushes, it also
    gives the NTK posterior variance: float64 for what is reported (`variance`), float32 for
    ranking the active sampler's candidates (`rank_variance`; measured against float64 in
    tests/components/test_uncertainty.py). Both conditioned once per model and training set
    (`uncertainty_model`)."""
    from components.learning import models as models_mod  # the learning package; imported only when used

    params = list(model.parameters())
    dtype = params[0].dtype if params else torch.float64

    def effects(u: np.ndarray) -> np.ndarray:
        out = models_mod.predict(model, torch.as_tensor(u, dtype=dtype))
        return out.detach().cpu().double().numpy()

    variance = rank = pick = None
    if train_u is not None:
        if not params:
            raise PlanningModelError(
                f"a {getattr(model, 'kind', type(model).__name__)} model has no parameters, so no NTK "
                f"posterior variance: active sampling needs a learned model (mlp or residual)"
            )
        tu = np.asarray(train_u, dtype=np.float64).reshape(-1, 3)

        def variance(u: np.ndarray) -> np.ndarray:
            return uncertainty_model(model, tu, sigma).variance(u).detach().cpu().double().numpy()

        def rank(u: np.ndarray) -> np.ndarray:
            return uncertainty_model(model, tu, sigma, "float32").variance(u).detach().cpu().double().numpy()

        if isinstance(model, models_mod.PushModel):
            def pick(u: np.ndarray, b: int) -> tuple[np.ndarray, np.ndarray]:
                from components.learning.uncertainty import check_inputs, network_inputs

                xq = check_inputs(model, u, "candidates")
                zq = network_inputs(model, xq)  # encoding and physics, once (cached on the model)
                var = uncertainty_model(model, tu, sigma, "float32").variance_of_inputs(xq, zq)
                rows = var.view(-1, b).argmin(1) + torch.arange(0, len(var), b, device=var.device)
                with torch.no_grad():  # the model's own head on the chosen rows: what `effects` computes
                    eff = model.head(zq[rows], model.base(xq)[rows])
                return rows.cpu().numpy(), eff.detach().cpu().double().numpy()

    return Predictor(effects, variance, name=str(getattr(model, "kind", type(model).__name__)), rank=rank, pick=pick)
