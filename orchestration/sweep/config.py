"""The sweep schema (`configs/sweeps/*.yaml`): which objects, models, strategies, seeds,
rounds and planning grid an experiment covers, validated as a whole before any work starts.

Field checks (types, ranges) are pydantic's; the cross checks that need the rest of the
project — that objects, strategies and tasks exist, that every planning data size is a number
of labelled pushes the learning runs actually reach and fits in the pool — live in
`check_sweep`, which the driver runs before touching a simulator or the tracking store.

The sweep is one typed root: it nests the owners' models (`TrainingConfig`, `ModelConfig`,
`AcquisitionOptions`, `SimConfig`, `PlannerConfig`), validated in one pass, so a typo in
`learning.training.epochs` fails when the YAML loads. `learning_config` and `task_config`
compose the fully resolved owner configs a cell runs with (`orchestration.sweep.cells`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, ValidationInfo, field_validator, model_validator

from components import paths
from components.config import (
    CONFIG_ROOT,
    REPO_ROOT,
    ConfigError,
    FolderName,
    Seed,
    SomePath,
    StrictModel,
    apply_overrides,
    flatten,
    load,
    read_yaml,
    validate,
)
from components.learning.acquisition import STRATEGIES
from components.learning.labellers import LabelsName
from components.learning.models import ModelConfig, TrainingConfig
from components.learning.rounds import AcquisitionOptions, LearningConfig
from components.method import Method
from components.objects import known_objects
from components.planning.protocol import PROTOCOLS, ProtocolName, protocol_settings
from components.planning.sampling import SAMPLERS, Sampler
from components.planning.tasks import TASKS_DIR, PlannerConfig, Task, TaskConfig, known_tasks, load_task
from components.push import DEFAULT_BOUNDS, PushBounds
from components.rl.config import RL_CONFIG, HACManConfig
from components.simulation.config import SimConfig
from orchestration.execution.remote_labels_config import RemoteLabelsConfig, check_config

SWEEPS_DIR = CONFIG_ROOT / "sweeps"

PosInt = Annotated[int, Field(gt=0)]
_LC = LearningConfig.model_fields  # the owner of the learning schedule's and the data sizes' defaults
NonNegInt = Annotated[int, Field(ge=0)]
# the model kinds a learning run trains (`components.learning.models.MODEL_KINDS` but the analytical one)
LearnedModel = Literal["mlp", "residual"]
# a planning grid's protocols: one of them, or every one (`components.planning.protocol.ProtocolName`)
ProtocolChoice = Literal["simulation", "authors", "both"]


def _unique(values: list[Any], what: str) -> list[Any]:
    seen = set()
    for v in values:
        if v in seen:
            raise ValueError(f"{what} lists {v!r} twice")
        seen.add(v)
    return values


def _listed(values: list[Any], what: str, if_empty: str) -> list[Any]:
    """A list that must name something, each thing once."""
    if not values:
        raise ValueError(f"{what} {if_empty}")
    return _unique(values, what)


class DataConfig(StrictModel):
    """Per-object datasets: collected by simulator actors if missing, then split pool / test."""

    n_pool: PosInt = _LC["n_pool"].default
    n_test: PosInt = _LC["n_test"].default
    # Extra pushes collected beyond pool + test, as a fraction, because pushes that fall off,
    # tip or do not settle are kept but are not usable; collection tops up if still short.
    spare: Annotated[float, Field(ge=0, le=1)] = 0.05
    seed: Seed = 0
    dir: SomePath = str(paths.DATASETS_DIR.relative_to(REPO_ROOT))  # relative to the repository root unless absolute
    simulation: SimConfig = Field(default_factory=SimConfig)  # collection, live labels and plan execution
    push_bounds: PushBounds = DEFAULT_BOUNDS  # the pushes collected, hence learned from and planned with

    @field_validator("dir")
    @classmethod
    def _dir_is_a_folder(cls, v: str) -> str:
        """A file where the datasets' folder belongs is refused when the config is read (so
        --dry-run says so), not after every cell has failed on it. A read-only folder is fine:
        its datasets may all be there already."""
        try:
            paths.check_output(paths.in_repo(v), "", writable=False)
        except paths.PathError as e:
            raise ValueError(str(e)) from None
        return v

    def path_for(self, obj: str) -> Path:
        return paths.dataset_path(obj, self.seed, self.dir)

    @property
    def n_collect(self) -> int:
        return int(round((self.n_pool + self.n_test) * (1 + self.spare)))


class LearningGrid(StrictModel):
    """Active-learning cells: object × model × strategy × seed."""

    models: list[LearnedModel] = ["mlp", "residual"]
    strategies: list[str] = ["random", "bait"]
    seeds: list[Seed] = [0, 1, 2, 3, 4]
    # the schedule's defaults are LearningConfig's (initial_size, rounds, batch_size): one source
    initial: PosInt = _LC["initial_size"].default  # pushes labelled before the first round, spread over the 4 sides
    rounds: NonNegInt = _LC["rounds"].default  # acquisition rounds after the initial batch
    batch: PosInt = _LC["batch_size"].default
    labels: LabelsName = "pool"
    remote: RemoteLabelsConfig = Field(default_factory=RemoteLabelsConfig)  # the robot server, with labels: remote
    # only these MODEL-STRATEGY runs of models × strategies (None: all), e.g. the ones a planning
    # sweep plans with: [mlp-random, residual-bait]
    methods: list[str] | None = None
    physics_baseline: bool = True  # one cell per object scoring the analytical model on the test set
    training: TrainingConfig = Field(default_factory=TrainingConfig)
    model: ModelConfig = Field(default_factory=ModelConfig)
    options: AcquisitionOptions = Field(default_factory=AcquisitionOptions)  # sigma, bait_mode, bait_oversample

    @field_validator("options", mode="before")
    @classmethod
    def _options_not_grid(cls, v: Any) -> Any:
        """A LearningConfig field the grid sets under another name: say which key to use."""
        grid = {"initial_size": "learning.initial", "rounds": "learning.rounds", "batch_size": "learning.batch",
                "n_pool": "data.n_pool", "n_test": "data.n_test", "model": "learning.model",
                "training": "learning.training"}
        clash = sorted(set(v) & set(grid)) if isinstance(v, dict) else []
        if clash:
            raise ValueError(f"set {', '.join(grid[k] for k in clash)} instead of learning.options.{clash[0]}")
        return v

    @field_validator("models", "strategies")
    @classmethod
    def _nonempty_unique(cls, v: list[Any], info: ValidationInfo) -> list[Any]:
        return _listed(v, f"learning.{info.field_name}", "must name at least one")

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v: list[int]) -> list[int]:
        if not v:
            raise ValueError("learning.seeds is empty: give at least one seed (the paper uses 0-4)")
        return _unique(v, "learning.seeds")

    @model_validator(mode="after")
    def _methods_in_grid(self) -> LearningGrid:
        if self.methods is not None:
            if not self.methods:
                raise ValueError("learning.methods is empty: name at least one MODEL-STRATEGY (or leave it out)")
            _unique(self.methods, "learning.methods")
            for m in self.methods:
                method = Method.parse(m)
                if method.model not in self.models or method.strategy not in self.strategies:
                    raise ValueError(f"learning.methods: {m!r} is not in learning.models {self.models} × "
                                     f"learning.strategies {self.strategies}")
        return self

    @property
    def remote_labels(self) -> RemoteLabelsConfig | None:
        """The robot server the learning cells label through (`labels: remote`), else None: the
        one reading of `labels` for a robot, so every branch on one (checks, cells, requests, the
        dry run) agrees, and `remote` set without it changes nothing."""
        return self.remote if self.labels == "remote" else None

    @property
    def simulated_labels(self) -> bool:
        """Whether the learning cells label live in simulators (`labels: simulator`): the one
        reading of `labels` for them, as `remote_labels` is for a robot."""
        return self.labels == "simulator"

    def learns(self, model: str, strategy: str) -> bool:
        """Whether the grid runs this model with this strategy."""
        return self.methods is None or str(Method(model, strategy)) in self.methods

    def sizes(self) -> list[int]:
        """Numbers of labelled pushes after the initial batch and after each round."""
        return [self.initial + r * self.batch for r in range(self.rounds + 1)]


class PlanningGrid(StrictModel):
    """Planning cells: task × sampler × model × data size × repetition."""

    enabled: bool = True
    tasks: list[str] = ["push_to_region", "push_to_edge"]
    samplers: list[Sampler] = list(SAMPLERS)
    # "MODEL-STRATEGY" pairs from the learning grid, e.g. mlp-random, residual-bait.
    models: list[str] = ["mlp-random", "residual-bait"]
    data_sizes: list[PosInt] = [10, 50, 100]
    problems: PosInt = 100
    repetitions: PosInt = 5
    closed_loop: bool = False
    # with closed_loop false: also run these data sizes closed loop (replanning), as extra cells
    # (the paper's closed-loop experiment, e.g. [100]), keyed plan/TASK/SAMPLER/MODEL/nN/closed/repR
    closed_loop_data_sizes: list[PosInt] = Field(default_factory=list)
    # the planning protocol(s) the cells run under (`components.planning.protocol`): 'simulation'
    # (ours, the default), 'authors' (as the authors' scripts ran it) or 'both', paired on the
    # same problems and models; a protocol's preset sits under the fields set in `planner`
    protocol: ProtocolChoice = "simulation"
    # only these MODEL-STRATEGY/SAMPLER pairs of models × samplers (None: every model with every
    # sampler), e.g. the paper's three curves: [residual-bait/uniform, residual-bait/active,
    # mlp-random/uniform]; uniform and active pair on the same problems wherever both are listed
    combinations: list[str] | None = None
    # the protocol(s) and pairs of the closed-loop cells that closed_loop_data_sizes adds (None:
    # planning.protocol and planning.combinations), e.g. closed loop under both protocols beside
    # an open-loop grid under the authors' only
    closed_loop_protocol: ProtocolChoice | None = None
    closed_loop_combinations: list[str] | None = None
    # the planner settings of every task: the fields set here (YAML or --set) override each task's
    # `planner:`; the rest stay the task's (`task_config` resolves them per task). Which learned
    # model each repetition plans with is `planner.repetition_seeds`: 'independent' (ours, and
    # e.g. `--set planning.planner.repetition_seeds=independent` under the authors' protocol)
    # plans repetition r with learning seed r's model on problem set r, so a claim covers every
    # seed's model; 'authors' plans every repetition with the first seed's model on problem set 0,
    # only SST's seed varying (the authors' repetitions)
    planner: PlannerConfig = Field(default_factory=PlannerConfig)

    @property
    def protocols(self) -> list[ProtocolName]:
        """The protocols the open-loop cells run under, in order."""
        return _protocols(self.protocol)

    @property
    def closed_protocols(self) -> list[ProtocolName]:
        """The protocols the cells of closed_loop_data_sizes run under, in order."""
        return _protocols(self.closed_loop_protocol or self.protocol)

    @property
    def all_protocols(self) -> list[ProtocolName]:
        """Every protocol some planning cell runs under, in order."""
        used = set(self.protocols) | (set(self.closed_protocols) if self.closed_loop_data_sizes else set())
        return [p for p in _protocols("both") if p in used]

    def plans(self, model: str, sampler: str, closed_extra: bool = False) -> bool:
        """Whether the grid plans with this MODEL-STRATEGY and sampler (in the cells that
        closed_loop_data_sizes adds, with `closed_extra`)."""
        chosen = self.closed_loop_combinations if closed_extra and self.closed_loop_combinations is not None \
            else self.combinations
        return chosen is None or f"{model}/{sampler}" in chosen

    @model_validator(mode="after")
    def _combinations_in_grid(self) -> PlanningGrid:
        for name in ("combinations", "closed_loop_combinations"):
            chosen = getattr(self, name)
            if chosen is None:
                continue
            if not chosen:
                raise ValueError(f"planning.{name} is empty: name at least one MODEL-STRATEGY/SAMPLER (or leave it out)")
            _unique(chosen, f"planning.{name}")
            for c in chosen:
                model, _, sampler = c.partition("/")
                if model not in self.models or sampler not in self.samplers:
                    raise ValueError(f"planning.{name}: {c!r} is not a MODEL-STRATEGY/SAMPLER of planning.models "
                                     f"{self.models} × planning.samplers {self.samplers}")
        if (self.closed_loop_protocol is not None or self.closed_loop_combinations is not None) \
                and not self.closed_loop_data_sizes:
            raise ValueError("planning.closed_loop_protocol and closed_loop_combinations choose the cells of "
                             "planning.closed_loop_data_sizes, which is empty")
        return self

    @model_validator(mode="after")
    def _protocol_here(self) -> PlanningGrid:
        if "protocol" in self.planner.model_fields_set:
            raise ValueError("set the planning protocol with planning.protocol (simulation | authors | both), "
                             "not planning.planner.protocol")
        return self

    @field_validator("tasks", "samplers", "models", "data_sizes")
    @classmethod
    def _nonempty_unique(cls, v: list[Any], info: ValidationInfo) -> list[Any]:
        return _listed(v, f"planning.{info.field_name}", "must name at least one (or set planning.enabled: false)")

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
            Method.parse(m)  # ValueError naming the expected shape
        return v


PAPER_INTERACTIONS = 100_000  # HACMan's budget per task in the paper's closed-loop figure


class HacmanGrid(StrictModel):
    """The RL baseline's cells (`rl/TASK/hacman/seedS`): HACMan trained on each task with each
    seed (`orchestration.sweep.rl_runner`), evaluated closed loop on the task's planning problems.
    Absent from a sweep, no rl cells; `--set hacman.KEY=VALUE` adds the block."""

    tasks: list[str] = ["push_to_region", "push_to_edge"]
    seeds: list[Seed] = [0]
    # interactions (pushes) each training runs; at most 100 x the paper's budget (a typo's extra
    # zeros, months of training here, are refused when the config is read)
    interactions: Annotated[int, Field(gt=0, le=100 * PAPER_INTERACTIONS)] = PAPER_INTERACTIONS
    # HACMan's settings over configs/rl/hacman.yaml, as `rl train --set` takes them, e.g.
    # {eval_every: 1000, scene: {gap: 0.05}}; resolved into each cell (`settings`)
    set: dict[str, Any] = Field(default_factory=dict)
    # simulator actors a training pushes on (its learning runs in the driver); the outcomes do
    # not depend on it, so it is not part of a cell's config
    workers: PosInt = 2

    @field_validator("tasks", "seeds")
    @classmethod
    def _nonempty_unique(cls, v: list[Any], info: ValidationInfo) -> list[Any]:
        return _listed(v, f"hacman.{info.field_name}", "is empty: name at least one (or leave the hacman block out)")

    @model_validator(mode="after")
    def _resolvable(self) -> HacmanGrid:
        envs = self.settings().envs  # a bad key or value of `set` fails here, when the sweep is read
        if self.interactions % envs:
            raise ValueError(f"hacman.interactions = {self.interactions} must be a multiple of envs = {envs} "
                             "(each round steps every parallel episode once)")
        return self

    def overrides(self) -> list[str]:
        """`set` as `KEY=VALUE` overrides (JSON values are YAML), what `rl train --set` takes."""
        return [f"{k}={json.dumps(v)}" for k, v in flatten(self.set).items()]

    def settings(self) -> HACManConfig:
        """HACMan's fully resolved settings: configs/rl/hacman.yaml with `set` applied."""
        try:
            data = apply_overrides(read_yaml(RL_CONFIG), self.overrides())
        except ConfigError as e:
            raise ValueError(f"hacman.set: {e}") from None
        return validate(HACManConfig, data, source=f"hacman.set over {RL_CONFIG.relative_to(REPO_ROOT)}")


class ResourcesConfig(StrictModel):
    """How many of each worker run at once. 0 = sized to the cluster by the driver."""

    simulators: NonNegInt = 0
    learners: NonNegInt = 0
    planners: NonNegInt = 0
    torch_threads: PosInt = 1  # per worker: many single-threaded workers beat a few oversubscribed ones
    # learning cells of one (object, model, strategy) labelled from the pool run on one learner in
    # lockstep, their fits one batched network (the same numbers, a fraction of the time): at most
    # this many seeds a group; 1 runs every seed on its own learner, 0 groups all ready seeds
    seeds_per_fit: NonNegInt = 0


class SweepConfig(StrictModel):
    name: FolderName
    description: str = ""
    objects: list[str]
    data: DataConfig = Field(default_factory=DataConfig)
    learning: LearningGrid = Field(default_factory=LearningGrid)
    planning: PlanningGrid = Field(default_factory=PlanningGrid)
    resources: ResourcesConfig = Field(default_factory=ResourcesConfig)
    # the RL baseline's cells; absent (and left out of the resolved config), none
    hacman: HacmanGrid | None = Field(default=None, exclude_if=lambda v: v is None)
    tracking_uri: str | None = None  # None: the embedded sqlite store under results/

    def cells_at_least(self) -> int:
        """A floor on the cells `expand` makes, from the grid alone: an absurd sweep is refused
        before it is expanded (`budget.cells_estimate`)."""
        lg, pg = self.learning, self.planning
        n = len(self.objects) * len(lg.models) * len(lg.strategies) * len(lg.seeds)
        if pg.enabled:
            n += len(pg.tasks) * len(pg.samplers) * len(pg.models) * len(pg.data_sizes) * pg.repetitions
        if self.hacman is not None:
            n += len(self.hacman.tasks) * len(self.hacman.seeds)
        return n

    @field_validator("objects")
    @classmethod
    def _objects(cls, v: list[str]) -> list[str]:
        return _unique(v, "objects")

    @model_validator(mode="after")
    def _some_objects(self) -> SweepConfig:
        """No object is a sweep of the RL baseline alone (no data, learning or planning cells)."""
        if not self.objects and (self.hacman is None or self.planning.enabled):
            raise ValueError("objects must name at least one object" + (
                "" if self.hacman is None else " (a sweep of the hacman block alone sets planning.enabled: false)"))
        return self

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


def _protocols(choice: ProtocolChoice) -> list[ProtocolName]:
    return list(PROTOCOLS) if choice == "both" else [choice]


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
            method = Method.parse(m)
            if method.model not in cfg.learning.models or method.strategy not in cfg.learning.strategies \
                    or not cfg.learning.learns(method.model, method.strategy):
                problems.append(f"planning.models: {m!r} is not learned by this sweep "
                                f"(learning.models {cfg.learning.models} × learning.strategies {cfg.learning.strategies}"
                                f"{f', learning.methods {cfg.learning.methods}' if cfg.learning.methods else ''})")
    if cfg.hacman is not None:
        for t in cfg.hacman.tasks:
            if t not in known_tasks():
                problems.append(f"hacman.tasks: unknown task {t!r}; known tasks: {', '.join(known_tasks())}")
    if problems:
        raise ConfigError(f"invalid sweep {cfg.name!r}: " + "; ".join(problems))
    if cfg.learning.remote_labels is not None:
        check_config(cfg.learning.remote_labels)
    if cfg.planning.enabled:  # the tasks with the sweep's planner settings must still be feasible
        for t in cfg.planning.tasks:
            for protocol in cfg.planning.all_protocols:
                task_config(cfg, t, protocol)


# ---- the owners' config models, resolved from the sweep ---------------------------------------

def learning_config(cfg: SweepConfig) -> LearningConfig:
    """The fully resolved `components.learning.rounds.LearningConfig` of the sweep's learning cells."""
    lg = cfg.learning
    return LearningConfig(model=lg.model, training=lg.training, initial_size=lg.initial, rounds=lg.rounds,
                          batch_size=lg.batch, n_pool=cfg.data.n_pool, n_test=cfg.data.n_test,
                          **lg.options.model_dump())


def planner_settings(planner: PlannerConfig) -> dict[str, Any]:
    """The planner fields a sweep sets explicitly (in its YAML or with --set)."""
    return planner.model_dump(mode="json", exclude_unset=True)


def task_config(cfg: SweepConfig, task: str, protocol: str | None = None) -> TaskConfig:
    """The task's fully resolved config under `protocol` (default: the sweep's first) with the
    sweep's planner settings applied over the protocol's preset (and checked feasible: `Task`
    raises ConfigError when it cannot work)."""
    base = load_task(task).cfg
    preset = protocol_settings(protocol or cfg.planning.protocols[0])
    sweep_set = {**preset, **planner_settings(cfg.planning.planner)}
    # unless set on purpose (task YAML or sweep), the rod the planner keeps clear of obstacles is
    # the one simulated, the active sampler's σ the one the models were learned with and the
    # pushes it samples those collected
    sim = cfg.data.simulation
    shared = {k: v for k, v in (("pusher_radius", sim.pusher_radius), ("pusher_clearance", sim.clearance),
                                ("sigma", cfg.learning.options.sigma), ("push_bounds", cfg.data.push_bounds))
              if k not in sweep_set and k not in base.planner.model_fields_set}
    planner = validate(PlannerConfig, {**base.planner.model_dump(mode="json"), **shared, **sweep_set},
                       source=f"sweep planning.planner for task {task!r}")
    resolved = base.model_copy(update={"planner": planner})
    Task(resolved)
    return resolved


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
