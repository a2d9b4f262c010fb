"""A sweep's finished runs read back from the MLflow store as tidy frames: the learning curves
(every stepped metric of every learning run), the physics baselines, the planning cells, their
problems (each planning run's `problems.csv` artifact, one table), and the failed cells with
their errors. The newest finished run per cell key counts; superseded runs (an older config of a
cell that finished again) never do."""

from __future__ import annotations

import math
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field

import pandas as pd

from components.config import ConfigError
from components.method import Method
from components.metrics import FAILURE_METRICS, LEARN_METRICS, PLAN_METRICS  # the names logged, read back
from components.planning.protocol import PRESETS
from orchestration.store import tracking as tr
from orchestration.store.runs import CellKind, RunStatus

PLAN_KEYS = ["task", "loop", "protocol", "sampler", "model", "strategy", "data_size", "repetition"]


@dataclass
class SweepRecords:
    """Everything the report needs, as tidy frames."""

    sweep: str
    learning: pd.DataFrame  # object, model, strategy, seed, n_labelled, test_se2, test_position, test_rotation
    baseline: pd.DataFrame  # object, test_se2, test_position, test_rotation
    planning: pd.DataFrame  # PLAN_KEYS + PLAN_METRICS
    failed: pd.DataFrame  # key, error
    parent_run_id: str | None
    # one row per planning problem (`components.records.ProblemRecord`'s columns), its cell's
    # identity (task, loop, protocol, sampler, model as MODEL-STRATEGY) taken from the run
    problems: pd.DataFrame = field(default_factory=pd.DataFrame)


def protocol_label(params: Mapping[str, str]) -> str:
    """The planning protocol a cell ran under, as its report rows name it: the preset's name
    (`components.planning.protocol`), with the plan-failure protocol added when it is not the
    preset's own (e.g. 'simulation+resolve'). Runs recorded before protocols existed ran the
    simulation protocol, with the plan-failure protocol they record."""
    name = params.get("protocol") or "simulation"
    failures = params.get("plan_failures") or PRESETS.get(name, {}).get("plan_failures", "bounded")
    return name if failures == PRESETS.get(name, {}).get("plan_failures") else f"{name}+{failures}"


PROBLEMS_ARTIFACT = "problems.csv"


def cell_problems(tracker: tr.Tracker, run: tr.RunRow) -> pd.DataFrame:
    """A planning run's problems (its `problems.csv` artifact; empty when it has none), each row
    named as the report names its cell: the run's protocol label, loop, sampler and method stand
    over the row's own words; data size and repetition come from the run when the rows lack them."""
    if PROBLEMS_ARTIFACT not in tracker.list_artifacts(run.run_id):
        return pd.DataFrame()
    with tempfile.TemporaryDirectory() as tmp:
        df = pd.read_csv(tracker.download_artifact(run.run_id, PROBLEMS_ARTIFACT, tmp))
    p = run.params
    if "closed_loop_policy" in df:
        df["closed_loop_policy"] = df["closed_loop_policy"].fillna("")
    for name in ("data_size", "repetition"):
        if name not in df:
            df[name] = int(p[name])
    return df.assign(task=p["task"], loop="closed" if p.get("closed_loop") == "True" else "open",
                     protocol=protocol_label(p), sampler=p["sampler"], model=str(Method(p["model"], p["strategy"])))


def collect(tracker: tr.Tracker, sweep: str) -> SweepRecords:
    """Read a sweep's finished child runs (the newest per cell key) from the store."""
    exp = tracker.find_experiment(sweep)
    if exp is None:
        known = ", ".join(tracker.experiment_names()) or "(none)"
        raise ConfigError(f"no sweep {sweep!r} in the tracking store {tracker.uri}; sweeps there: {known}")
    parent_id = tracker.sweep_run(exp)
    newest: dict[str, tr.RunRow] = {}
    failed_rows = []
    for r in tracker.runs(exp, f"tags.`{tr.TAG_ROLE}` = 'cell'"):
        key = r.tags.get(tr.TAG_CELL_KEY)
        if key is None or r.tags.get(tr.TAG_SUPERSEDED):
            continue
        if r.status == RunStatus.FINISHED:
            newest[key] = r
        elif r.status == RunStatus.FAILED:
            failed_rows.append({"key": key, "error": r.tags.get(tr.TAG_ERROR, "")[-300:]})
    learn_rows, base_rows, plan_rows, problems = [], [], [], []
    for r in newest.values():
        kind = r.tags.get(tr.TAG_CELL_KIND)
        p = r.params
        if kind == CellKind.LEARN:
            hist = {m: dict(tracker.metric_history(r.run_id, m)) for m in LEARN_METRICS}
            for n in sorted(hist["test_se2"]):
                learn_rows.append({"object": p["object"], "model": p["model"], "strategy": p["strategy"],
                                   "seed": int(p["seed"]), "n_labelled": int(n),
                                   **{m: hist[m].get(n, math.nan) for m in LEARN_METRICS}})
        elif kind == CellKind.BASELINE:
            base_rows.append({"object": p["object"], **{m: r.metrics.get(m, math.nan) for m in LEARN_METRICS}})
        elif kind == CellKind.PLAN:
            plan_rows.append({"task": p["task"], "loop": "closed" if p.get("closed_loop") == "True" else "open",
                              "protocol": protocol_label(p), "sampler": p["sampler"],
                              "model": p["model"], "strategy": p["strategy"], "data_size": int(p["data_size"]),
                              "repetition": int(p["repetition"]),
                              **{m: r.metrics.get(m, math.nan) for m in PLAN_METRICS + FAILURE_METRICS}})
            problems.append(cell_problems(tracker, r))
    failed = pd.DataFrame(failed_rows, columns=["key", "error"])
    failed = failed[~failed["key"].isin(newest.keys())] if len(failed) else failed
    return SweepRecords(sweep, pd.DataFrame(learn_rows, columns=["object", "model", "strategy", "seed", "n_labelled",
                                                                 *LEARN_METRICS]),
                        pd.DataFrame(base_rows, columns=["object", *LEARN_METRICS]),
                        pd.DataFrame(plan_rows, columns=[*PLAN_KEYS, *PLAN_METRICS, *FAILURE_METRICS]),
                        failed.drop_duplicates("key", keep="last"), parent_id, problems_table(problems))


def problems_table(frames: list[pd.DataFrame]) -> pd.DataFrame:
    """The planning runs' problems as one table, rows in a stable order (the pairing key's
    columns first, as far as the runs recorded them), so that a seeded bootstrap over it gives
    the same numbers from the same records."""
    frames = [f for f in frames if not f.empty]
    if not frames:
        return pd.DataFrame()
    df = pd.concat(frames, ignore_index=True)
    order = [c for c in ("task", "protocol", "loop", "closed_loop_policy", "model", "model_seed", "data_size",
                         "repetition", "problem", "sampler") if c in df]
    return df.sort_values(order, kind="stable").reset_index(drop=True)
