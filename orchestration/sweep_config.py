"""The sweep schema (`configs/sweeps/*.yaml`): which objects, models, strategies, seeds,
rounds and planning grid an experiment covers, validated as a whole before any work starts.

Field checks (types, ranges) are pydantic's; the cross checks that need the rest of the
project — that objects, strategies and tasks exist, that every planning data size is a number
of labelled pushes the learning runs actually reach and fits in the pool — live in
`check_sweep`, which the driver runs before touching a simulator or the tracking store.

The learning and planning modules own their configs (`components.learning`,
`components.planning`); the sweep carries their overrides as mappings and `check_sweep`
validates them with those owners' models, so a typo in `learning.training.epochs` fails here.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from components.acquisition import STRATEGIES
from components.config import CONFIG_ROOT, REPO_ROOT, ConfigError, StrictModel, load, validate
from components.learning import LearningConfig
from components.models import ModelConfig
from components.objects import known_objects
from components.planning.tasks import TASKS_DIR, TaskConfig, known_tasks, load_task
from components.simulation.config import SimConfig

SWEEPS_DIR = CONFIG_ROOT / "sweeps"

PosInt = Annotated[int, Field(gt=0)]
NonNegInt = Annotated[int, Field(ge=0)]


def _unique(values: list[Any], what: str) -> list[Any]:
    seen = set()
    for v in values:
        if v in seen:
            raise ValueError(f"{what} lists {v!r} twice")
        seen.add(v)
    return values


class DataConfig(StrictModel):
    """Per-object datasets: collected by simulator actors if missing, then split pool / test."""

    n_pool: PosInt = 9000
    n_test: PosInt = 1000
    # Extra pushes collected beyond pool + test, as a fraction, because pushes that fall off,
    # tip or do not settle are kept but are not usable; collection tops up if still short.
    spare: Annotated[float, Field(ge=0, le=1)] = 0.05
    seed: NonNegInt = 0
    dir: str = "results/datasets"  # relative to the repository root unless absolute
    simulation: dict[str, Any] = Field(default_factory=dict)  # overrides for the simulator config

    def path_for(self, obj: str) -> Path:
        d = Path(self.dir)
        if not d.is_absolute():
            d = REPO_ROOT / d
        return d / f"{obj}-seed{self.seed}.parquet"

    @property
    def n_collect(self) -> int:
        return int(round((self.n_pool + self.n_test) * (1 + self.spare)))


class LearningGrid(StrictModel):
    """Active-learning cells: object × model × strategy × seed."""

    models: list[Literal["mlp", "residual"]] = ["mlp", "residual"]
    strategies: list[str] = ["random", "bait"]
    seeds: list[NonNegInt] = [0, 1, 2, 3, 4]
    initial: PosInt = 10  # pushes labelled before the first round, spread over the 4 sides
    rounds: NonNegInt = 9  # acquisition rounds after the initial batch
    batch: PosInt = 10
    labels: Literal["pool", "simulator"] = "pool"
    physics_baseline: bool = True  # one cell per object scoring the analytical model on the test set
    training: dict[str, Any] = Field(default_factory=dict)  # overrides of components.models.TrainingConfig
    model: dict[str, Any] = Field(default_factory=dict)  # overrides of components.models.ModelConfig
    # the other fields of components.learning.LearningConfig: sigma, bait_mode, bait_oversample
    options: dict[str, Any] = Field(default_factory=dict)

    @field_validator("models", "strategies")
    @classmethod
    def _nonempty_unique(cls, v: list[Any], info) -> list[Any]:
        if not v:
            raise ValueError(f"learning.{info.field_name} must name at least one")
        return _unique(v, f"learning.{info.field_name}")

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v: list[int]) -> list[int]:
        if not v:
            raise ValueError("learning.seeds is empty: give at least one seed (the paper uses 0-4)")
        return _unique(v, "learning.seeds")

    def sizes(self) -> list[int]:
        """Numbers of labelled pushes after the initial batch and after each round."""
        return [self.initial + r * self.batch for r in range(self.rounds + 1)]


class PlanningGrid(StrictModel):
    """Planning cells: task × sampler × model × data size × repetition."""

    enabled: bool = True
    tasks: list[str] = ["push_to_region", "push_to_edge"]
    samplers: list[Literal["uniform", "active"]] = ["uniform", "active"]
    # "MODEL-STRATEGY" pairs from the learning grid, e.g. mlp-random, residual-bait.
    models: list[str] = ["mlp-random", "residual-bait"]
    data_sizes: list[PosInt] = [10, 50, 100]
    problems: PosInt = 100
    repetitions: PosInt = 5
    closed_loop: bool = False
    # with closed_loop false: also run these data sizes closed loop (replanning), as extra cells
    # (the paper's closed-loop experiment, e.g. [100]), keyed plan/TASK/SAMPLER/MODEL/nN/closed/repR
    closed_loop_data_sizes: list[PosInt] = Field(default_factory=list)
    planner: dict[str, Any] = Field(default_factory=dict)  # overrides for the planner config (time limit, radii)

    @field_validator("tasks", "samplers", "models", "data_sizes")
    @classmethod
    def _nonempty_unique(cls, v: list[Any], info) -> list[Any]:
        if not v:
            raise ValueError(f"planning.{info.field_name} must name at least one (or set planning.enabled: false)")
        return _unique(v, f"planning.{info.field_name}")

    @model_validator(mode="after")
    def _closed_sizes(self) -> PlanningGrid:
        _unique(self.closed_loop_data_sizes, "planning.closed_loop_data_sizes")
        if self.closed_loop and self.closed_loop_data_sizes:
            raise ValueError("planning.closed_loop_data_sizes adds closed-loop cells to an open-loop grid; with "
                             "planning.closed_loop: true every cell is closed loop already — set one of them")
        return self

    @field_validator("models")
    @classmethod
    def _model_names(cls, v: list[str]) -> list[str]:
        for m in v:
            if m.count("-") != 1 or not all(m.split("-")):
                raise ValueError(f"planning model {m!r} must look like MODEL-STRATEGY, e.g. residual-bait")
        return v


class ResourcesConfig(StrictModel):
    """How many of each worker run at once. 0 = sized to the cluster by the driver."""

    simulators: NonNegInt = 0
    learners: NonNegInt = 0
    planners: NonNegInt = 0
    torch_threads: PosInt = 1  # per worker: many single-threaded workers beat a few oversubscribed ones


class SweepConfig(StrictModel):
    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]+$")]
    description: str = ""
    objects: list[str]
    data: DataConfig = Field(default_factory=DataConfig)
    learning: LearningGrid = Field(default_factory=LearningGrid)
    planning: PlanningGrid = Field(default_factory=PlanningGrid)
    resources: ResourcesConfig = Field(default_factory=ResourcesConfig)
    tracking_uri: str | None = None  # None: the embedded sqlite store under results/

    @field_validator("objects")
    @classmethod
    def _objects(cls, v: list[str]) -> list[str]:
        if not v:
            raise ValueError("objects must name at least one object")
        return _unique(v, "objects")

    @model_validator(mode="after")
    def _sizes(self) -> SweepConfig:
        lg = self.learning
        top = lg.sizes()[-1]
        if top > self.data.n_pool:
            raise ValueError(f"learning labels up to {top} pushes ({lg.initial} + {lg.rounds} rounds × {lg.batch}) "
                             f"but data.n_pool is only {self.data.n_pool}")
        if self.planning.enabled:
            for n in [*self.planning.data_sizes, *self.planning.closed_loop_data_sizes]:
                if n > self.data.n_pool:
                    raise ValueError(f"planning.data_sizes: {n} is larger than the pool (data.n_pool = {self.data.n_pool})")
                if n not in lg.sizes():
                    raise ValueError(f"planning.data_sizes: {n} is not a number of labelled pushes the learning runs "
                                     f"reach; reachable: {lg.sizes()}")
        return self


# ---- cross checks against the rest of the project -------------------------------------------

def task_object(task: str) -> str:
    """The object a planning task pushes; an unknown task lists the known ones."""
    if task not in known_tasks():
        raise ConfigError(f"unknown task {task!r}; known tasks: {', '.join(known_tasks()) or '(none in configs/tasks)'}")
    return load(TaskConfig, TASKS_DIR / f"{task}.yaml").object


def check_sweep(cfg: SweepConfig) -> None:
    """Everything about a sweep that can be checked without running it; raises ConfigError."""
    problems: list[str] = []
    objs = known_objects()
    for o in cfg.objects:
        if o not in objs:
            problems.append(f"objects: unknown object {o!r}; known objects: {', '.join(objs)}")
    strategies = sorted(STRATEGIES)
    for s in cfg.learning.strategies:
        if s not in strategies:
            problems.append(f"learning.strategies: unknown strategy {s!r}; known: {', '.join(strategies)}")
    if cfg.planning.enabled:
        for t in cfg.planning.tasks:
            try:
                o = task_object(t)
            except ConfigError as e:
                problems.append(f"planning.tasks: {e}")
                continue
            if o not in cfg.objects:
                problems.append(f"planning.tasks: task {t!r} pushes {o!r}, which is not in objects {cfg.objects}")
        for m in cfg.planning.models:
            model, strategy = m.split("-")
            if model not in cfg.learning.models or strategy not in cfg.learning.strategies:
                problems.append(f"planning.models: {m!r} is not learned by this sweep "
                                f"(learning.models {cfg.learning.models} × learning.strategies {cfg.learning.strategies})")
    if problems:
        raise ConfigError(f"invalid sweep {cfg.name!r}:\n  " + "\n  ".join(problems))
    # The owners' schemas validate the overrides the sweep passes through.
    learning_config(cfg)
    simulation_config(cfg.data.simulation)
    if cfg.planning.enabled:
        for t in cfg.planning.tasks:
            load_task_config(t, cfg.planning.planner)


# ---- the owners' config models, composed from the sweep's overrides ---------------------------

_GRID_KEYS = {"initial_size": "initial", "rounds": "rounds", "batch_size": "batch", "n_pool": "data.n_pool",
              "n_test": "data.n_test", "model": "model", "training": "training"}


def learning_config_from(c: dict[str, Any]):
    """components.learning.LearningConfig for one learning cell's resolved config."""
    opts = dict(c.get("options") or {})
    clash = sorted(set(opts) & set(_GRID_KEYS))
    if clash:
        raise ConfigError(f"learning.options: set {', '.join('learning.' + _GRID_KEYS[k] for k in clash)} "
                          f"instead of learning.options.{clash[0]}")
    data = {"model": c.get("model_config") or {}, "training": c.get("training") or {},
            "initial_size": c["initial"], "rounds": c["rounds"], "batch_size": c["batch"],
            "n_pool": c["n_pool"], "n_test": c["n_test"], **opts}
    return validate(LearningConfig, data, source="sweep learning (training / model / options)")


def learning_config(cfg: SweepConfig):
    lg = cfg.learning
    return learning_config_from({"options": lg.options, "model_config": lg.model, "training": lg.training,
                                 "initial": lg.initial, "rounds": lg.rounds, "batch": lg.batch,
                                 "n_pool": cfg.data.n_pool, "n_test": cfg.data.n_test})


def model_config(overrides: dict[str, Any]):
    return validate(ModelConfig, overrides, source="sweep learning.model")


def simulation_config(overrides: dict[str, Any]):
    return validate(SimConfig, overrides, source="sweep data.simulation")


def planner_overrides(planner: dict[str, Any]) -> list[str]:
    """The sweep's planner settings as task-config overrides (planner.KEY=VALUE)."""
    return [f"planner.{k}={json.dumps(v)}" for k, v in planner.items()]


def load_task_config(task: str, planner: dict[str, Any]):
    """The task (components.planning.tasks.Task) with the sweep's planner settings applied."""
    return load_task(task, planner_overrides(planner))


def sweep_path(name_or_path: str) -> Path:
    """`quick` → configs/sweeps/quick.yaml; a path is used as given."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return p
    return SWEEPS_DIR / f"{name_or_path}.yaml"


def load_sweep(name_or_path: str, overrides: list[str] | tuple[str, ...] = (), check: bool = True) -> SweepConfig:
    """Read, override, validate and cross-check a sweep config."""
    path = sweep_path(name_or_path)
    if not path.is_file():
        known = sorted(p.stem for p in SWEEPS_DIR.glob("*.yaml"))
        raise ConfigError(f"sweep config not found: {path}; known sweeps: {', '.join(known)}")
    cfg = load(SweepConfig, path, overrides)
    if check:
        check_sweep(cfg)
    return cfg
