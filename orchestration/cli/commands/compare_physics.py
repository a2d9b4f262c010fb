"""`activepusher compare-physics`: how far the analytical (Lynch) model is from simulated pushes,
per object and side — the gap the residual model is there to close."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from components import dataset, se2
from components.config import ConfigError, validate
from components.learning.models import ModelConfig
from components.objects import ObjectConfig, load_object
from components.physics import C_RATIO
from orchestration.cli import options
from orchestration.cli.commands.predict import physics_effects


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("compare-physics", help="SE(2) error of the analytical push model on a simulated dataset")
    p.add_argument("--data", type=options.input_file("--data"), action="append", required=True,
                   help="dataset parquet (repeatable)")
    p.add_argument("--c-ratio", type=options.config_value(ModelConfig, "c_ratio", "--c-ratio"), default=C_RATIO,
                   help=f"frictional moment/force ratio c (m, default {C_RATIO})")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--between", action="store_true",
                   help="also the SE(2) difference between the datasets' effects on the same push ids (e.g. the "
                        "same pushes collected with geometry mesh and primitives: --set object.geometry=primitives)")
    p.set_defaults(func=run)


def _object_of(path: Path) -> ObjectConfig:
    meta = dataset.read_metadata(path)
    if "object_config" in meta:
        return validate(ObjectConfig, meta["object_config"], f"object stored in {path}")
    if "object" in meta:
        return load_object(meta["object"])
    raise ConfigError(f"{path}: no object recorded in its metadata")


def compare(path: Path, c_ratio: float = C_RATIO) -> dict:
    """Per side and overall: mean/median SE(2) error ‖Δp‖ + 0.2|Δθ| of the analytical model, its
    position and rotation parts, and the error of predicting no motion (for scale)."""
    try:
        df = dataset.read(path)
    except dataset.DatasetError as e:
        raise ConfigError(str(e)) from None
    obj = _object_of(path)
    u, obs = dataset.arrays(df)
    if len(u) == 0:
        raise ConfigError(f"{path}: no pushes with status 'ok'")
    pred = physics_effects(u, obj.size_xy, c_ratio).numpy()
    err = se2.se2_error(pred, obs)
    pos, rot = se2.position_error(pred, obs), se2.rotation_error(pred, obs)
    zero = se2.se2_error(np.zeros_like(obs), obs)

    def stats(mask: np.ndarray) -> dict:
        return {"n": int(mask.sum()), "se2_mean": float(err[mask].mean()), "se2_median": float(np.median(err[mask])),
                "position_mean": float(pos[mask].mean()), "rotation_mean": float(rot[mask].mean()),
                "no_motion_se2_mean": float(zero[mask].mean())}

    sides = {str(s): stats(u[:, 0] == s) for s in range(4) if (u[:, 0] == s).any()}
    counts = df["status"].value_counts().to_dict()
    return {"data": str(path), "object": obj.name, "c_ratio": c_ratio, "statuses": {k: int(v) for k, v in counts.items()},
            "all": stats(np.ones(len(u), bool)), "per_side": sides}


def between(a: Path, b: Path) -> dict:
    """SE(2) difference of two datasets' effects on the push ids both have ok, per side and overall."""
    try:
        da, db = dataset.read(a), dataset.read(b)
    except dataset.DatasetError as e:
        raise ConfigError(str(e)) from None
    m = da[da.status == "ok"].merge(db[db.status == "ok"], on="push_id", suffixes=("_a", "_b"))
    same = (m[["side_a", "offset_a", "distance_a"]].to_numpy() == m[["side_b", "offset_b", "distance_b"]].to_numpy()).all(1)
    if not len(m) or not same.all():
        raise ConfigError(f"--between: {a} and {b} do not share pushes (collect both with the same --seed)")
    ya, yb = m[["dx_a", "dy_a", "dtheta_a"]].to_numpy(), m[["dx_b", "dy_b", "dtheta_b"]].to_numpy()
    err = se2.se2_error(ya, yb)
    side = m["side_a"].to_numpy()
    per = {str(s): float(err[side == s].mean()) for s in range(4) if (side == s).any()}
    common = set(da.push_id) & set(db.push_id)
    status_a, status_b = (d.set_index("push_id").loc[sorted(common), "status"] for d in (da, db))
    changed = int((status_a != status_b).sum())
    return {"a": str(a), "b": str(b), "n": int(len(m)), "se2_mean": float(err.mean()), "se2_median": float(np.median(err)),
            "position_mean": float(se2.position_error(ya, yb).mean()), "rotation_mean": float(se2.rotation_error(ya, yb).mean()),
            "per_side": per, "status_changes": changed}


def _same_object(a: Path, b: Path) -> None:
    """`--between` compares the same pushes of one object collected two ways (geometry, timestep):
    two objects' effects differ by their shapes, which says nothing about either."""
    try:
        names = [_object_of(p).name for p in (a, b)]
    except dataset.DatasetError as e:
        raise ConfigError(str(e)) from None
    if names[0] != names[1]:
        raise ConfigError(f"--between: {a} holds {names[0]!r} but {b} holds {names[1]!r}: compare two datasets of the "
                          "same object (e.g. collected with geometry mesh and primitives)")


def run(args: argparse.Namespace) -> int:
    if args.between:  # before any work
        if len(args.data) != 2:
            raise ConfigError("--between needs exactly two --data files")
        _same_object(*args.data)
    results = [compare(p, args.c_ratio) for p in args.data]
    pair = between(*args.data) if args.between else None
    if args.json:
        print(json.dumps(results + ([pair] if pair else []), indent=1))
        return 0
    for r in results:
        st = ", ".join(f"{k} {v}" for k, v in r["statuses"].items())
        print(f"{r['object']}  ({r['data']}; {st}; c_ratio {r['c_ratio']})")
        print(f"  {'side':>4} {'n':>5} {'SE2 mean':>9} {'median':>8} {'pos[m]':>8} {'rot[rad]':>8} {'no-motion':>9}")
        for side, s in [*r["per_side"].items(), ("all", r["all"])]:
            print(f"  {side:>4} {s['n']:>5} {s['se2_mean']:>9.4f} {s['se2_median']:>8.4f} {s['position_mean']:>8.4f} "
                  f"{s['rotation_mean']:>8.4f} {s['no_motion_se2_mean']:>9.4f}")
    if pair:
        sides = ", ".join(f"side {k} {v:.4f}" for k, v in pair["per_side"].items())
        print(f"between the two on the same {pair['n']} ok pushes: SE(2) difference mean {pair['se2_mean']:.4f}, "
              f"median {pair['se2_median']:.4f} ({sides}); status changes {pair['status_changes']}")
    return 0
