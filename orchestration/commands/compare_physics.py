"""`activepusher compare-physics`: how far the analytical (Lynch) model is from simulated pushes,
per object and side — the gap the residual model is there to close."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from components import dataset, se2
from components.config import ConfigError
from components.objects import ObjectConfig, load_object
from components.physics import C_RATIO, push_physics


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("compare-physics", help="SE(2) error of the analytical push model on a simulated dataset")
    p.add_argument("--data", type=Path, action="append", required=True, help="dataset parquet (repeatable)")
    p.add_argument("--c-ratio", type=float, default=C_RATIO, help="frictional moment/force ratio c (m)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)


def _object_of(path: Path) -> ObjectConfig:
    meta = dataset.read_metadata(path)
    if "object_config" in meta:
        return ObjectConfig.model_validate(meta["object_config"])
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
    pred = push_physics(torch.as_tensor(u), obj.size_xy, c_ratio=c_ratio).numpy()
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


def run(args: argparse.Namespace) -> int:
    results = [compare(p, args.c_ratio) for p in args.data]
    if args.json:
        print(json.dumps(results, indent=1))
        return 0
    for r in results:
        st = ", ".join(f"{k} {v}" for k, v in r["statuses"].items())
        print(f"{r['object']}  ({r['data']}; {st}; c_ratio {r['c_ratio']})")
        print(f"  {'side':>4} {'n':>5} {'SE2 mean':>9} {'median':>8} {'pos[m]':>8} {'rot[rad]':>8} {'no-motion':>9}")
        for side, s in [*r["per_side"].items(), ("all", r["all"])]:
            print(f"  {side:>4} {s['n']:>5} {s['se2_mean']:>9.4f} {s['se2_median']:>8.4f} {s['position_mean']:>8.4f} "
                  f"{s['rotation_mean']:>8.4f} {s['no_motion_se2_mean']:>9.4f}")
    return 0
