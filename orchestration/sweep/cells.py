"""A sweep expanded into cells: the units of work the driver schedules, records and resumes.

A cell has a stable key (its identity across reruns: `learn/mug/residual-bait/seed0`), a kind,
a typed spec (`DataSpec`, `BaselineSpec`, `LearnSpec`, `PlanSpec`, `RLSpec`) that nests the owners' fully
resolved configs — every value, code defaults included, so a changed default reruns the cell on
resume and shows in MLflow — and the keys of the cells whose results it needs. The spec is the
cell's one source of truth: what runs reads it. `Cell.config` is the spec as JSON, derived once
(hashed into `config_hash`, logged as MLflow params, saved in the cell's result.json and next to
its checkpoints); nothing reads a setting back from it.

  data/OBJ                                       the object's dataset (collected if missing)
  baseline/OBJ                                   the analytical model scored on the test set
  learn/OBJ/MODEL-STRATEGY/seedS                 one active-learning run
  plan/TASK/SAMPLER/MODEL-STRATEGY/nN/repR       planning + execution of the task's problems
  plan/TASK/SAMPLER/MODEL-STRATEGY/nN/closed/repR  the same, closed loop (planning.closed_loop_data_sizes)
  plan/TASK/SAMPLER/MODEL-STRATEGY/nN[/closed]/authors/repR  the same under the authors' protocol
  rl/TASK/hacman/seedS                           the RL baseline trained on the task (the hacman block)

Planning repetition r uses the learning run of seed `seeds[r % len(seeds)]` at N labelled
pushes, problem seed r and SST seed r (`planner.repetition_seeds: independent`, ours; set it
under the authors' protocol to plan with every seed's model); under `repetition_seeds:
authors` every repetition uses the first seed's model and problem set 0, only SST's seed r
varying. Uniform and active sampling, the two models and the two protocols are compared on the
same problems. `learning.methods`, `planning.combinations` and the closed_loop_* options leave
cells out of the grid; the cells they keep have the keys and hashes they have without them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, computed_field

from components.config import ConfigError, StrictModel, config_hash, differences
from components.learning.labellers import LabelsName
from components.learning.models import ModelConfig
from components.learning.rounds import LearningConfig
from components.method import Method
from components.objects import ObjectConfig, check_stored_object, load_object
from components.planning.protocol import ProtocolName, protocol_settings
from components.planning.sampling import Sampler
from components.planning.tasks import PlannerConfig, TaskConfig, load_task
from components.push import PushBounds
from components.rl.config import HACManConfig
from components.simulation.config import SimConfig
from orchestration.execution.remote_labels_config import RemoteLabelsConfig
from orchestration.store.runs import CellKind
from orchestration.sweep.config import LearnedModel, SweepConfig, learning_config, task_config, task_object


class DataSpec(StrictModel):
    """A dataset to collect: the object as configured today and the simulator settings."""

    object: str
    object_config: ObjectConfig
    seed: int
    n: int  # pushes to collect first (pool + test + spare)
    n_pool: int
    n_test: int
    path: str
    simulation: SimConfig
    push_bounds: PushBounds


class _OnData(StrictModel):
    object: str
    data_seed: int
    n_pool: int
    n_test: int
    dataset: str


class BaselineSpec(_OnData):
    """The analytical model scored on the object's test set."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, populate_by_name=True)
    model: Literal["physics"] = "physics"
    physics: ModelConfig = Field(alias="model_config")  # the key workers read


class LearnSpec(_OnData):
    """One active-learning run with its fully resolved LearningConfig."""

    model: LearnedModel
    strategy: str
    seed: int
    labels: LabelsName
    learning: LearningConfig
    # the settings of where the labels come from, each set with its `labels` only (`expand`, from
    # `LearningGrid.remote_labels` and `simulated_labels`): readers ask for the settings they need
    simulation: SimConfig | None = None  # labels: simulator only: the simulators' settings
    # labels: remote only (absent otherwise, so other cells' hashes do not change): the robot server
    remote: RemoteLabelsConfig | None = Field(default=None, exclude_if=lambda v: v is None)

    @property
    def live(self) -> bool:
        """Labelled by simulators replaying the recorded starts (`labels: simulator`)."""
        return self.simulation is not None

    @property
    def from_pool(self) -> bool:
        """Labelled from the pool's recorded effects (`labels: pool`): neither simulators nor a robot."""
        return self.simulation is None and self.remote is None


class PlanSpec(StrictModel):
    """Planning + execution of a task's problems with one learned model."""

    task: str
    task_config: TaskConfig  # resolved: the task's YAML with the sweep's planner settings
    object: str
    sampler: Sampler
    model: LearnedModel
    strategy: str
    data_size: int
    repetition: int
    learn_seed: int
    problem_seed: int  # draws the starts
    plan_seed: int  # seeds SST
    problems: int
    closed_loop: bool
    learn_cell: str
    simulation: SimConfig  # executions run under the dataset's physics, checked against this

    # Two planner settings again at the top of the JSON, as params the report groups runs by.
    # Derived, not stored: `task_config.planner` is their one source, so they cannot disagree;
    # computed fields are serialized after the fields, in this order, which keeps the JSON, the
    # MLflow params and the hashes the cells had when they were fields (set from the planner).
    # A spec is never rebuilt from its JSON (which, holding them, a PlanSpec would refuse).
    @computed_field  # type: ignore[prop-decorator]
    @property
    def plan_failures(self) -> str:
        return self.task_config.planner.plan_failures

    @computed_field  # type: ignore[prop-decorator]
    @property
    def protocol(self) -> ProtocolName:
        return self.task_config.planner.protocol


class RLSpec(StrictModel):
    """One HACMan training on a task (`orchestration.sweep.rl_runner`), evaluated closed loop on
    the task's planning problems; it needs no other cell."""

    task: str
    task_config: TaskConfig  # the task as configured: its problems, obstacles and table
    seed: int
    interactions: int
    hacman: HACManConfig  # resolved: configs/rl/hacman.yaml with the sweep's hacman.set
    simulation: SimConfig  # the pushes run under the sweep's physics, as the planners' executions do


CellSpec = DataSpec | BaselineSpec | LearnSpec | PlanSpec | RLSpec
KINDS: dict[type[StrictModel], CellKind] = {DataSpec: CellKind.DATA, BaselineSpec: CellKind.BASELINE,
                                           LearnSpec: CellKind.LEARN, PlanSpec: CellKind.PLAN, RLSpec: CellKind.RL}
SPECS: dict[CellKind, type[StrictModel]] = {kind: spec for spec, kind in KINDS.items()}


def _json(spec: BaseModel) -> dict[str, Any]:
    return spec.model_dump(mode="json", by_alias=True)


@dataclass(frozen=True)
class Cell:
    """One unit of work: its key, its typed spec (the one source of what it runs: every reader
    reads the spec) and the cells it needs, with their config hashes (`upstream`, set by
    `expand`). Its JSON form and hash are derived from these once."""

    key: str
    spec: CellSpec
    deps: tuple[str, ...] = field(default=())
    upstream: tuple[tuple[str, str], ...] = field(default=())  # (dependency's key, its config hash)

    @property
    def kind(self) -> CellKind:
        return KINDS[type(self.spec)]

    @cached_property
    def config(self) -> dict[str, Any]:
        """The spec as JSON, plus `upstream` (what is hashed, logged as MLflow params, saved in
        result.json and next to checkpoints, and handed to a remote labeller); never read back."""
        data = _json(self.spec)
        return {**data, "upstream": dict(self.upstream)} if self.upstream else data

    @cached_property
    def config_hash(self) -> str:
        return config_hash(_hashed(self.config))

    @property
    def slug(self) -> str:
        """The key as a folder name."""
        return self.key.replace("/", "__")


def _hashed(config: dict[str, Any]) -> dict[str, Any]:
    """A cell's config as its hash sees it: every value, but the planner fields added after
    sweeps had recorded results (`PlannerConfig.ADDED_FIELDS`) where they hold their default and
    the protocol's preset keeps it — what those results ran with — so adding a field reruns only
    the cells whose behaviour it changes."""
    planner = config.get("task_config", {}).get("planner")
    if not isinstance(planner, dict):
        return config
    preset = protocol_settings(planner.get("protocol", "simulation"))
    fields = PlannerConfig.model_fields

    def unchanged(k: str, v: Any) -> bool:
        return k in PlannerConfig.ADDED_FIELDS and v == fields[k].default and preset.get(k, v) == v

    kept = {k: v for k, v in planner.items() if not unchanged(k, v)}
    return {**config, "task_config": {**config["task_config"], "planner": kept}}


def learn_key(obj: str, model: str, strategy: str, seed: int) -> str:
    return f"{CellKind.LEARN}/{obj}/{Method(model, strategy)}/seed{seed}"


def expand(cfg: SweepConfig) -> list[Cell]:
    """All cells of a sweep, dependencies before dependents."""
    data = cfg.data
    lg = cfg.learning
    sim = data.simulation
    cells: list[Cell] = []
    for obj in cfg.objects:
        data_spec = DataSpec(object=obj, object_config=load_object(obj), seed=data.seed, n=data.n_collect,
                        n_pool=data.n_pool, n_test=data.n_test, path=str(data.path_for(obj)), simulation=sim,
                        push_bounds=data.push_bounds)
        cells.append(Cell(f"data/{obj}", data_spec))
    learning = learning_config(cfg)
    for obj in cfg.objects:
        common: dict[str, Any] = {"object": obj, "data_seed": data.seed, "n_pool": data.n_pool,
                                  "n_test": data.n_test, "dataset": str(data.path_for(obj))}
        if lg.physics_baseline:
            cells.append(Cell(f"baseline/{obj}", BaselineSpec(**common, physics=lg.model), (f"data/{obj}",)))
        for model in lg.models:
            for strategy in (s for s in lg.strategies if lg.learns(model, s)):
                for seed in lg.seeds:
                    learn_spec = LearnSpec(**common, model=model, strategy=strategy, seed=seed, labels=lg.labels,
                                           learning=learning, simulation=sim if lg.simulated_labels else None,
                                           remote=lg.remote_labels)
                    cells.append(Cell(learn_key(obj, model, strategy, seed), learn_spec, (f"data/{obj}",)))
    pg = cfg.planning
    if pg.enabled:
        # (data size, closed loop, key tag, one of closed_loop_data_sizes' cells)
        runs = [(n, pg.closed_loop, "", False) for n in pg.data_sizes]
        runs += [(n, True, "/closed", True) for n in pg.closed_loop_data_sizes]
        for protocol in pg.all_protocols:
            ptag = "" if protocol == "simulation" else f"/{protocol}"
            tasks = {t: task_config(cfg, t, protocol) for t in pg.tasks}
            for task in pg.tasks:
                obj = task_object(task)
                authors = tasks[task].planner.repetition_seeds == "authors"
                for sampler in pg.samplers:
                    for m in pg.models:
                        method = Method.parse(m)
                        for n, closed, tag, extra in runs:
                            if protocol not in (pg.closed_protocols if extra else pg.protocols) \
                                    or not pg.plans(m, sampler, extra):
                                continue
                            for rep in range(pg.repetitions):
                                seed = lg.seeds[0 if authors else rep % len(lg.seeds)]
                                dep = learn_key(obj, method.model, method.strategy, seed)
                                spec = PlanSpec(task=task, task_config=tasks[task], object=obj, sampler=sampler,
                                                model=method.model, strategy=method.strategy, data_size=n,
                                                repetition=rep, learn_seed=seed, problem_seed=0 if authors else rep,
                                                plan_seed=rep, problems=pg.problems, closed_loop=closed,
                                                learn_cell=dep, simulation=sim)
                                key = f"{CellKind.PLAN}/{task}/{sampler}/{method}/n{n}{tag}{ptag}/rep{rep}"
                                cells.append(Cell(key, spec, (dep,)))
    if cfg.hacman is not None:
        settings = cfg.hacman.settings()
        for task in cfg.hacman.tasks:
            task_cfg = load_task(task).cfg
            for seed in cfg.hacman.seeds:
                rl = RLSpec(task=task, task_config=task_cfg, seed=seed, interactions=cfg.hacman.interactions,
                            hacman=settings, simulation=sim)
                cells.append(Cell(rl_key(task, seed), rl))
    return _chain_hashes(cells)


def rl_key(task: str, seed: int) -> str:
    return f"{CellKind.RL}/{task}/hacman/seed{seed}"


def check_stored_datasets(cells: list[Cell]) -> None:
    """Before any work: a dataset already on disk must have been collected with the object,
    simulator settings and push bounds its data cell resolves today, else ConfigError naming the differing
    fields (learning, live labels and execution must all see one object and one physics)."""
    from components import dataset as ds

    for c in cells:
        spec = c.spec
        if not isinstance(spec, DataSpec) or not spec.path or not Path(spec.path).is_file():
            continue
        path = spec.path
        meta = ds.read_metadata(path)
        check_stored_object(meta, spec.object_config, f"dataset {path}")
        written = _json(spec)  # compared as the metadata holds them, in JSON
        for stored, mine in (("sim", "simulation"), ("bounds", "push_bounds")):
            diff = differences(written[mine], meta[stored]) if stored in meta else []
            if diff:
                raise ConfigError(f"dataset {path} was collected with other settings than this sweep's data.{mine} "
                                  f"(differs in: {', '.join(f'{mine}.{k}' for k in diff)}); collect it again "
                                  "(another data.dir) or set them back")


def _chain_hashes(cells: list[Cell]) -> list[Cell]:
    """Put each dependency's config hash into the dependent's config, so changing how a model
    is learned (or its data collected) also reruns the planning that used it."""
    hashes: dict[str, str] = {}
    out = []
    for c in cells:
        if c.deps:
            c = Cell(c.key, c.spec, c.deps, tuple((d, hashes[d]) for d in c.deps))
        hashes[c.key] = c.config_hash
        out.append(c)
    return out


def count_by_kind(cells: list[Cell]) -> dict[CellKind, int]:
    out: dict[CellKind, int] = {}
    for c in cells:
        out[c.kind] = out.get(c.kind, 0) + 1
    return out
