"""One active-learning run, the paper's protocol: an initial batch spread evenly over the four
faces, then rounds of fit → score on the test set → acquire a batch → label.

Labels come from a labeller (`components.learning.labellers`): the pool dataset's own effects
(the paper's pool-based protocol), live simulators or a robot, or any callable mapping pushes
(B, 3) to effects (B, 3). A label row that is not finite (the push failed: the object fell off,
tipped, ...) is recorded but not trained on.

Every random choice derives from (seed, round, purpose) through numpy's SeedSequence, and the
model is rebuilt and retrained from scratch each round, so a run is a pure function of its
inputs: a dead learner is restarted with `resume=` the records it had already reported, and
continues exactly where it stopped.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Annotated, Any

import numpy as np
from pydantic import Field

from components.config import ConfigError
from components.learning import models as mdl
from components.learning.acquisition import AcquisitionOptions, Strategy
from components.learning.labellers import Labeller, as_labeller
from components.metrics import test_errors
from components.records import RoundRecord

PosInt = Annotated[int, Field(gt=0)]
LabelSource = np.ndarray | Labeller | Callable[[np.ndarray], Any]  # what `run` takes (`labellers.as_labeller`)


class LearningConfig(AcquisitionOptions):
    """Everything numeric about one active-learning run; the defaults are the paper's."""

    model: mdl.ModelConfig = Field(default_factory=mdl.ModelConfig)
    training: mdl.TrainingConfig = Field(default_factory=mdl.TrainingConfig)
    initial_size: PosInt = 10  # spread evenly over the four faces
    rounds: Annotated[int, Field(ge=0)] = 9  # acquisition rounds after the initial batch: 10 → 100
    batch_size: PosInt = 10
    n_pool: PosInt = 9000
    n_test: PosInt = 1000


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


def check_arguments(kind: str, strategy: str, config: LearningConfig) -> Strategy:
    """The strategy with the config's options; raises for an unknown kind or strategy, or physics
    with a kernel strategy (the physics model has no parameters, hence no NTK, and learns nothing)."""
    if kind not in mdl.MODEL_KINDS:
        raise ConfigError(f"unknown model kind {kind!r}; known kinds: {', '.join(mdl.MODEL_KINDS)}")
    chosen = config.strategy(strategy)
    if kind == "physics" and chosen.needs_kernel:
        raise ConfigError(
            f"the physics model has no parameters, so it has no NTK for {strategy!r} to use and learns nothing "
            "from labels: run it with strategy 'random' (its error is the same every round)"
        )
    return chosen


def check_pool_size(config: LearningConfig, n_pool: int) -> None:
    """The run labels initial + rounds × batch pool pushes: they must exist."""
    needed = config.initial_size + config.rounds * config.batch_size
    if needed > n_pool:
        raise ConfigError(
            f"{config.initial_size} initial + {config.rounds} rounds × {config.batch_size} = {needed} pushes, "
            f"but the pool holds only {n_pool}"
        )


@dataclass(frozen=True)
class LearningData:
    """The arrays a run chooses from and is scored on, as given (`check_run` checks them): the
    pool's pushes (N, 3), the test pushes (M, 3) and their effects (M, 3). The pool's effects are
    not here: they are one labeller among others (`LabelSource`)."""

    pool_u: Any
    test_u: Any
    test_y: Any


@dataclass(frozen=True)
class RunSpec:
    """What a run is, apart from its seed and its labels: the runs of one spec differ only in
    their seed, which is what lets `run_seeds` fit them as one network."""

    object_name: str
    size_xy: Any  # the object's footprint (x, y) in metres
    kind: str  # a `models.MODEL_KINDS`
    strategy: str  # an `acquisition.STRATEGIES`
    config: LearningConfig = field(default_factory=LearningConfig)


def check_run(data: LearningData, spec: RunSpec, seed: int) -> tuple[Strategy, np.ndarray, np.ndarray, np.ndarray]:
    """Every check `run` makes before its first fit: (the strategy, pool pushes, test pushes,
    test effects) or a ConfigError. A caller that writes files for a run calls it first, so a
    refused run leaves nothing behind."""
    config = spec.config
    chosen = check_arguments(spec.kind, spec.strategy, config)
    _check_seed(seed)
    pool = mdl.check_pushes(data.pool_u, "pool pushes")
    test = mdl.check_pushes(data.test_u, "test pushes")
    test_eff = mdl.check_effects(data.test_y, len(test), "test effects")
    check_pool_size(config, len(pool))
    if len(test) == 0:
        raise ConfigError("the test set is empty")
    mdl.build_model(spec.kind, spec.size_xy, config.model)  # bad size_xy fails here, before any labelling
    return chosen, pool, test, test_eff


def run(data: LearningData, labeller: LabelSource, spec: RunSpec, *, seed: int = 0,
        on_round: Callable[[RoundRecord], None] | None = None,
        resume: Sequence[RoundRecord] | None = None) -> list[RoundRecord]:
    """Run (or continue) one active-learning run; returns one record per round.

    Round r's record (r = 0 … rounds; `components.records.RoundRecord`): n_labelled, test_se2 /
    test_position / test_rotation (mean over the test set), chosen (pool indices labelled just
    before this round's fit; round 0: the initial batch), chosen_effects, labelled (all pool
    indices so far), train_loss, fit_seconds, select_seconds and checkpoint (the bytes of a
    `models.checkpoint_payload`: state dict and meta; `models.payload_from_bytes` reads it).
    `on_round(record)` is called as each finishes.

    `resume`: the records of an earlier call with the same arguments (at least the rounds it
    reported; checkpoints optional). Their choices and labels are replayed, nothing is
    re-labelled, and the run continues with the next round.
    """
    each = None if on_round is None else (lambda _i, rec: on_round(rec))
    return run_seeds(data, labeller, spec, seeds=[seed], resumes=[list(resume or [])], on_round=each)[0]


def run_seeds(data: LearningData, labeller: LabelSource, spec: RunSpec, *, seeds: Sequence[int],
              resumes: Sequence[Sequence[RoundRecord]] | None = None, last_rounds: Sequence[int] | None = None,
              on_round: Callable[[int, RoundRecord], None] | None = None) -> list[list[RoundRecord]]:
    """Runs that differ only in their seed, in lockstep; returns each seed's records, as `run`
    returns them for that seed alone.

    Why: a round's fit of a 10k-parameter net on 10–100 pushes is dispatch overhead, not
    arithmetic, so the seeds' fits cost about one when done as one batched network. Each round,
    every run chooses and labels its own batch with its own model, then the runs whose training
    sets have one size are fitted together (`models.fit_seeds`, which ends bit for bit as each
    seed's own `fit`); a run whose failed labels left it a different size is fitted alone. The
    records are `run`'s for each seed, except `fit_seconds`, each run's share of its group's fit
    (so summing them counts the worker's time once) beside `fitted_together`, the group's size.

    `resumes[i]`: seed i's records so far (see `run`); `last_rounds[i]`: the last round seed i
    runs in this call (default: the config's last); `on_round(i, record)` as each round of seed
    i finishes.
    """
    config = spec.config
    if not seeds:
        raise ConfigError("run_seeds needs at least one seed")
    acquire, pool, test, test_eff = check_run(data, spec, seeds[0])
    for s in seeds:
        _check_seed(s)
    resumes = list(resumes) if resumes is not None else [[] for _ in seeds]
    last = list(last_rounds) if last_rounds is not None else [config.rounds] * len(seeds)
    if not len(resumes) == len(last) == len(seeds):
        raise ConfigError(f"run_seeds needs one resume and one last round per seed: {len(seeds)} seeds, "
                          f"{len(resumes)} resumes, {len(last)} last rounds")
    label_fn = as_labeller(labeller, pool)
    runs = [_Run(pool, spec, int(s), resume) for s, resume in zip(seeds, resumes)]
    while True:
        due = [i for i, r in enumerate(runs) if r.next_round <= min(last[i], config.rounds)]
        if not due:
            return [r.records for r in runs]
        selected = [runs[i].choose_and_label(acquire, label_fn) for i in due]
        fitted = _fit_together([runs[i] for i in due])
        for i, (chosen, new, select_seconds), (model, hist) in zip(due, selected, fitted):
            rec = runs[i].record(model, hist, chosen, new, select_seconds, test, test_eff)
            if on_round is not None:
                on_round(i, rec)


def _check_seed(seed: Any) -> None:
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed must be a whole number ≥ 0, got {seed}")


class _Run:
    """One run between rounds: its records, the pool pushes labelled so far with their effects,
    and the model of its last round (the one that chooses the next batch)."""

    def __init__(self, pool: np.ndarray, spec: RunSpec, seed: int, resume: Sequence[RoundRecord]) -> None:
        self.pool, self.spec, self.config, self.seed = pool, spec, spec.config, seed
        self.records: list[RoundRecord] = []
        self.labelled = np.zeros(0, dtype=np.int64)
        self.effects = np.zeros((0, 3))
        last_checkpoint: bytes | None = None
        for rec in resume:
            if rec.round != len(self.records):
                raise ConfigError(f"resume records must be rounds 0, 1, …; got round {rec.round} "
                                  f"at position {len(self.records)}")
            self.labelled = np.concatenate([self.labelled, np.asarray(rec.chosen, dtype=np.int64)])
            self.effects = np.concatenate([self.effects, np.asarray(rec.chosen_effects, dtype=np.float64).reshape(-1, 3)])
            last_checkpoint = rec.checkpoint
            self.records.append(rec)
        self.model: mdl.PushModel | None = None
        if self.records and self.next_round <= self.config.rounds:  # the model that made the last reported round
            if last_checkpoint is not None:
                self.model, _ = mdl.model_from_payload(mdl.payload_from_bytes(last_checkpoint))
            else:
                self.model = self.fit_alone(self.records[-1].round)[0]

    @property
    def next_round(self) -> int:
        return len(self.records)

    @property
    def usable(self) -> np.ndarray:
        """Which labels are trained on: the finite ones (a failed push is recorded, not learned)."""
        return np.asarray(np.isfinite(self.effects).all(1))

    def choose_and_label(self, acquire: Strategy, label_fn: Labeller) -> tuple[np.ndarray, np.ndarray, float]:
        """The next round's batch (the initial one, or acquired by the last model), labelled and
        added to the training set; returns (chosen, their effects, seconds choosing)."""
        t0, r = time.perf_counter(), self.next_round
        if r == 0:
            chosen = initial_batch(self.pool, self.config.initial_size, self.seed)
        else:
            assert self.model is not None
            rest = np.setdiff1d(np.arange(len(self.pool)), self.labelled)
            pick = acquire.select(self.model, self.pool[self.labelled[self.usable]], self.pool[rest],
                                  self.config.batch_size, sigma=self.config.sigma,
                                  seed=derived_seed(self.seed, r, "select"))
            chosen = rest[pick]
        select_seconds = time.perf_counter() - t0
        new = label_fn.label(chosen)
        self.labelled = np.concatenate([self.labelled, chosen])
        self.effects = np.concatenate([self.effects, new])
        return chosen, new, select_seconds

    def fresh_model(self, r: int) -> mdl.PushModel:
        return mdl.build_model(self.spec.kind, self.spec.size_xy, self.config.model, seed=derived_seed(self.seed, r, "init"))

    def training_set(self) -> tuple[np.ndarray, np.ndarray]:
        ok = self.usable
        return self.pool[self.labelled[ok]], self.effects[ok]

    def fit_alone(self, r: int) -> tuple[mdl.PushModel, mdl.FitHistory]:
        """A fresh model of round r trained on the usable labels so far."""
        model = self.fresh_model(r)
        hist = mdl.fit(model, *self.training_set(), self.config.training, seed=derived_seed(self.seed, r, "train"))
        return model, hist

    def record(self, model: mdl.PushModel, hist: mdl.FitHistory, chosen: np.ndarray, new: np.ndarray,
               select_seconds: float, test: np.ndarray, test_eff: np.ndarray) -> RoundRecord:
        """This round's record, with `model` (fitted on the labels so far) as the run's model now."""
        r, ok = self.next_round, self.usable
        self.model = model
        errs = test_errors(mdl.predict(model, test), test_eff, self.config.training.w_o)
        # the training pushes travel with the checkpoint: active planning conditions on them
        spec = self.spec
        meta = {"object": spec.object_name, "kind": spec.kind, "size_xy": [float(s) for s in spec.size_xy],
                "round": r, "strategy": spec.strategy,
                "seed": self.seed, "n_labelled": int(ok.sum()), "train_pushes": self.pool[self.labelled[ok]].tolist(),
                "model_config": self.config.model.model_dump(mode="json")}
        rec = RoundRecord(
            round=r, n_labelled=int(ok.sum()), n_failed=int((~ok).sum()),
            test_se2=errs["test_se2"], test_position=errs["test_position"], test_rotation=errs["test_rotation"],
            chosen=chosen.tolist(), chosen_effects=new.tolist(), labelled=self.labelled.tolist(),
            train_loss=hist["loss"][-1] if hist["loss"] else None, fit_seconds=hist["seconds"],
            fitted_together=hist.get("seeds_fitted_together", 1), select_seconds=select_seconds,
            checkpoint=mdl.payload_bytes(mdl.checkpoint_payload(model, meta)))
        self.records.append(rec)
        return rec


def _fit_together(runs: list[_Run]) -> list[tuple[mdl.PushModel, mdl.FitHistory]]:
    """Each run's fresh model of its next round, fitted on its labels so far: runs whose training
    sets have one size as one batched network (`models.fit_seeds`), the others alone. Returns
    (model, history) per run, in order; a history's `seconds` is the run's share of its group's."""
    out: dict[int, tuple[mdl.PushModel, mdl.FitHistory]] = {}
    groups: dict[int, list[int]] = {}
    data = [r.training_set() for r in runs]
    for i, (u, _) in enumerate(data):
        groups.setdefault(len(u), []).append(i)
    training = runs[0].config.training
    for size, members in groups.items():
        models = [runs[i].fresh_model(runs[i].next_round) for i in members]
        seeds = [derived_seed(runs[i].seed, runs[i].next_round, "train") for i in members]
        if len(members) > 1 and size > 0 and mdl.has_fused_engine(models[0]):
            hists = mdl.fit_seeds(models, [data[i] for i in members], seeds, training)
            for h in hists:  # each its own dict
                h["seconds"] = h["seconds"] / len(members)
        else:
            hists = [mdl.fit(m, *data[i], training, seed=s) for m, i, s in zip(models, members, seeds)]
        out.update({i: (m, h) for i, m, h in zip(members, models, hists)})
    return [out[i] for i in range(len(runs))]

