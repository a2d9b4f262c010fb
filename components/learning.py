"""One active-learning run, the paper's protocol: an initial batch spread evenly over the four
faces, then rounds of fit → score on the test set → acquire a batch → label.

Labels come from a labeller: the pool dataset's own effects (the paper's pool-based protocol)
or any callable mapping pushes (B, 3) to effects (B, 3) (live simulators). A label row that is
not finite (the push failed: the object fell off, tipped, ...) is recorded but not trained on.

Every random choice derives from (seed, round, purpose) through numpy's SeedSequence, and the
model is rebuilt and retrained from scratch each round, so a run is a pure function of its
inputs: a dead learner is restarted with `resume=` the records it had already reported, and
continues exactly where it stopped.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field

from components import acquisition as acq
from components import models as mdl
from components.config import ConfigError, StrictModel
from components.metrics import test_errors
from components.uncertainty import SIGMA

Labeller = Callable[[np.ndarray], np.ndarray]
PosInt = Annotated[int, Field(gt=0)]


class AcquisitionOptions(StrictModel):
    """How a batch is acquired: the GP noise and BAIT's variant. A sweep sets these as
    `learning.options.*`; `LearningConfig` inherits them, so each is defined once."""

    sigma: Annotated[float, Field(gt=0)] = SIGMA  # σ_d, the GP noise of the NTK posterior
    bait_mode: Literal["forward_backward", "forward"] = acq.OPTIONS["bait"]["mode"]  # BAIT's defaults are acquisition's
    bait_oversample: Annotated[float, Field(ge=1)] = acq.OPTIONS["bait"]["oversample"]


class LearningConfig(AcquisitionOptions):
    """Everything numeric about one active-learning run; the defaults are the paper's."""

    model: mdl.ModelConfig = Field(default_factory=mdl.ModelConfig)
    training: mdl.TrainingConfig = Field(default_factory=mdl.TrainingConfig)
    initial_size: PosInt = 10  # spread evenly over the four faces
    rounds: Annotated[int, Field(ge=0)] = 9  # acquisition rounds after the initial batch: 10 → 100
    batch_size: PosInt = 10
    n_pool: PosInt = 9000
    n_test: PosInt = 1000

    def strategy_options(self, strategy: str) -> dict[str, Any]:
        return {"mode": self.bait_mode, "oversample": self.bait_oversample} if strategy == "bait" else {}


def derived_seed(seed: int, round_: int, purpose: str) -> int:
    """A 31-bit seed that depends only on (seed, round, purpose)."""
    tag = int.from_bytes(purpose.encode()[:8].ljust(8, b"\0"), "little")
    return int(np.random.SeedSequence([int(seed), int(round_), tag]).generate_state(1)[0] & 0x7FFFFFFF)


def initial_batch(pool_u: np.ndarray, size: int, seed: int) -> np.ndarray:
    """`size` pool indices spread as evenly as possible over the four sides (the remainder
    goes to randomly chosen sides; a side with too few pushes is topped up from the others)."""
    rng = np.random.default_rng(derived_seed(seed, 0, "initial"))
    if size > len(pool_u):
        raise ConfigError(f"initial batch of {size} is larger than the pool ({len(pool_u)} pushes)")
    counts = np.full(4, size // 4)
    counts[rng.choice(4, size=size % 4, replace=False)] += 1
    chosen: list[int] = []
    for side in range(4):
        idx = np.flatnonzero(pool_u[:, 0] == side)
        chosen += rng.choice(idx, size=min(counts[side], len(idx)), replace=False).tolist()
    if len(chosen) < size:
        rest = np.setdiff1d(np.arange(len(pool_u)), chosen)
        chosen += rng.choice(rest, size=size - len(chosen), replace=False).tolist()
    return np.array(chosen, dtype=np.int64)


class PoolLabeller:
    """Labels from the pool dataset itself (the paper's protocol): the effect stored for a push."""

    def __init__(self, effects: Any, n_pool: int) -> None:
        self.effects = mdl.check_effects(effects, n_pool, "pool effects")

    def by_index(self, idx: np.ndarray) -> np.ndarray:
        return self.effects[idx]


def _as_labeller(labeller: np.ndarray | Labeller | PoolLabeller, n_pool: int) -> Labeller | PoolLabeller:
    if isinstance(labeller, PoolLabeller) or callable(labeller):
        return labeller
    return PoolLabeller(labeller, n_pool)


def _label(labeller: Labeller | PoolLabeller, pool_u: np.ndarray, idx: np.ndarray) -> np.ndarray:
    if isinstance(labeller, PoolLabeller):
        return labeller.by_index(idx)
    out = np.asarray(labeller(pool_u[idx].copy()), dtype=np.float64)
    if out.shape != (len(idx), 3):
        raise ValueError(f"the labeller returned shape {out.shape} for {len(idx)} pushes; expected ({len(idx)}, 3)")
    return out


def check_arguments(kind: str, strategy: str, config: LearningConfig) -> dict[str, Any]:
    """The strategy's options; raises for an unknown kind or strategy, or physics with a kernel
    strategy (the physics model has no parameters, hence no NTK, and learns nothing)."""
    if kind not in mdl.MODEL_KINDS:
        raise ConfigError(f"unknown model kind {kind!r}; known kinds: {', '.join(mdl.MODEL_KINDS)}")
    opts = acq.check_strategy(strategy, config.strategy_options(strategy))
    if kind == "physics" and strategy != "random":
        raise ConfigError(
            f"the physics model has no parameters, so it has no NTK for {strategy!r} to use and learns nothing "
            "from labels: run it with strategy 'random' (its error is the same every round)"
        )
    return opts


def check_pool_size(config: LearningConfig, n_pool: int) -> None:
    """The run labels initial + rounds × batch pool pushes: they must exist."""
    needed = config.initial_size + config.rounds * config.batch_size
    if needed > n_pool:
        raise ConfigError(
            f"{config.initial_size} initial + {config.rounds} rounds × {config.batch_size} = {needed} pushes, "
            f"but the pool holds only {n_pool}"
        )


def run(
    pool_u: Any,
    labeller: np.ndarray | Labeller | PoolLabeller,
    test_u: Any,
    test_y: Any,
    *,
    kind: str,
    strategy: str,
    size_xy: Any,
    object_name: str,
    config: LearningConfig | None = None,
    seed: int = 0,
    on_round: Callable[[dict[str, Any]], None] | None = None,
    resume: list[dict[str, Any]] | None = None,
) -> list[dict[str, Any]]:
    """Run (or continue) one active-learning run; returns one record per round.

    Round r's record (r = 0 … rounds): n_labelled, test_se2 / test_position / test_rotation
    (mean over the test set), chosen (pool indices labelled just before this round's fit; round
    0: the initial batch), chosen_effects, labelled (all pool indices so far), train_loss,
    fit_seconds, select_seconds and checkpoint (a `models.checkpoint_payload`: state dict and
    meta; write it with `models.write_payload`). `on_round(record)` is called as each finishes.

    `resume`: the records of an earlier call with the same arguments (at least the rounds it
    reported; checkpoints optional). Their choices and labels are replayed, nothing is
    re-labelled, and the run continues with the next round.
    """
    config = config or LearningConfig()
    opts = check_arguments(kind, strategy, config)
    pool = mdl.check_pushes(pool_u, "pool pushes")
    test = mdl.check_pushes(test_u, "test pushes")
    test_eff = mdl.check_effects(test_y, len(test), "test effects")
    check_pool_size(config, len(pool))
    if len(test) == 0:
        raise ConfigError("the test set is empty")
    label_fn = _as_labeller(labeller, len(pool))
    mdl.build_model(kind, size_xy, config.model)  # bad size_xy fails here, before any labelling

    records: list[dict[str, Any]] = []
    labelled = np.zeros(0, dtype=np.int64)
    effects = np.zeros((0, 3))
    last_payload: dict[str, Any] | None = None
    for rec in resume or []:
        if rec["round"] != len(records):
            raise ConfigError(f"resume records must be rounds 0, 1, …; got round {rec['round']} at position {len(records)}")
        labelled = np.concatenate([labelled, np.asarray(rec["chosen"], dtype=np.int64)])
        effects = np.concatenate([effects, np.asarray(rec["chosen_effects"], dtype=np.float64).reshape(-1, 3)])
        last_payload = rec.get("checkpoint")
        records.append(rec)
    if records and records[-1]["round"] >= config.rounds:
        return records

    def meta(r: int) -> dict[str, Any]:
        ok = np.isfinite(effects).all(1)
        # the training pushes travel with the checkpoint: active planning conditions on them
        return {"object": object_name, "kind": kind, "size_xy": [float(s) for s in size_xy], "round": r,
                "strategy": strategy, "seed": int(seed), "n_labelled": int(ok.sum()),
                "train_pushes": pool[labelled[ok]].tolist(),
                "model_config": config.model.model_dump(mode="json")}

    model: mdl.PushModel | None = None
    if records:  # the model that made the last reported round, to choose the next batch
        if last_payload is not None:
            model, _ = mdl.model_from_payload(last_payload)
        else:
            model = _fit(kind, size_xy, config, seed, records[-1]["round"], pool, labelled, effects)[0]

    for r in range(len(records), config.rounds + 1):
        t0 = time.perf_counter()
        if r == 0:
            chosen = initial_batch(pool, config.initial_size, seed)
        else:
            assert model is not None
            rest = np.setdiff1d(np.arange(len(pool)), labelled)
            ok = np.isfinite(effects).all(1)
            pick = acq.select(strategy, model, pool[labelled[ok]], pool[rest], config.batch_size,
                              sigma=config.sigma, seed=derived_seed(seed, r, "select"), **opts)
            chosen = rest[pick]
        select_seconds = time.perf_counter() - t0
        new = _label(label_fn, pool, chosen)
        labelled = np.concatenate([labelled, chosen])
        effects = np.concatenate([effects, new])
        model, hist = _fit(kind, size_xy, config, seed, r, pool, labelled, effects)
        errs = test_errors(mdl.predict(model, test), test_eff, config.training.w_o)
        ok = np.isfinite(effects).all(1)
        rec = {
            "round": r,
            "n_labelled": int(ok.sum()),
            "n_failed": int((~ok).sum()),
            **errs,  # test_se2, test_position, test_rotation
            "chosen": chosen.tolist(),
            "chosen_effects": new.tolist(),
            "labelled": labelled.tolist(),
            "train_loss": hist["loss"][-1] if hist["loss"] else None,
            "fit_seconds": hist["seconds"],
            "select_seconds": select_seconds,
            "checkpoint": mdl.checkpoint_payload(model, meta(r)),
        }
        records.append(rec)
        if on_round is not None:
            on_round(rec)
    return records


def _fit(kind: str, size_xy: Any, config: LearningConfig, seed: int, r: int, pool: np.ndarray,
         labelled: np.ndarray, effects: np.ndarray) -> tuple[mdl.PushModel, dict[str, Any]]:
    """A fresh model of round r trained on the usable labels so far."""
    model = mdl.build_model(kind, size_xy, config.model, seed=derived_seed(seed, r, "init"))
    ok = np.isfinite(effects).all(1)
    hist = mdl.fit(model, pool[labelled[ok]], effects[ok], config.training, seed=derived_seed(seed, r, "train"))
    return model, hist


def summary(record: dict[str, Any]) -> dict[str, Any]:
    """A record without its checkpoint: what goes into a JSON results file or MLflow."""
    return {k: v for k, v in record.items() if k != "checkpoint"}
