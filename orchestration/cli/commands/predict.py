"""`activepusher predict`: the analytical push model's effect for pushes on a named object."""

from __future__ import annotations

import argparse

import numpy as np
import torch

from components import push as push_mod
from components.learning.models import ModelConfig
from components.objects import known_objects, load_object
from components.physics import C_RATIO, push_physics
from orchestration.cli import options


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("predict", help="predict push effects with the analytical (Lynch) model")
    p.add_argument("--object", required=True, help=f"one of {', '.join(known_objects())}")
    p.add_argument("--push", action="append", required=True, metavar="SIDE,OFFSET,DISTANCE",
                   help="a push, e.g. 0,0.2,0.1 (repeatable)")
    p.add_argument("--c-ratio", type=options.config_value(ModelConfig, "c_ratio", "--c-ratio"), default=C_RATIO,
                   help=f"frictional moment/force ratio c (m, default {C_RATIO})")
    p.set_defaults(func=run)


def _parse(text: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise push_mod.InvalidPushError(f"--push {text!r}: expected three numbers SIDE,OFFSET,DISTANCE") from None
    if len(vals) != 3:
        raise push_mod.InvalidPushError(f"--push {text!r}: expected three numbers SIDE,OFFSET,DISTANCE")
    return vals


def physics_effects(u: np.ndarray, size_xy: tuple[float, float], c_ratio: float) -> torch.Tensor:
    """The analytical model's effects, or a UsageError naming --c-ratio where they are not finite
    numbers (c² overflows for c near 1e154, and a c far beyond the object's size means nothing):
    a table of NaN is never an answer."""
    from orchestration.cli.errors import UsageError

    effect = push_physics(torch.as_tensor(u), size_xy, c_ratio=c_ratio)
    if not bool(torch.isfinite(effect).all()):
        raise UsageError(f"--c-ratio {c_ratio:g}: the analytical model's effects are not finite numbers; c is a "
                         f"length of the order of the object's size (default {C_RATIO} m)")
    return effect


def run(args: argparse.Namespace) -> int:
    obj = load_object(args.object)
    u = push_mod.validate([_parse(t) for t in args.push])
    effect = physics_effects(u, obj.size_xy, args.c_ratio)
    print(f"object {obj.name}  size_xy {obj.size_xy[0]:.4f} x {obj.size_xy[1]:.4f} m  c_ratio {args.c_ratio}")
    print(f"{'side':>4} {'offset':>7} {'dist[m]':>8} | {'dx[m]':>8} {'dy[m]':>8} {'dθ[rad]':>8}")
    for (s, o, d), (dx, dy, dth) in zip(u.tolist(), effect.tolist()):
        print(f"{int(s):>4} {o:>7.3f} {d:>8.3f} | {dx:>8.4f} {dy:>8.4f} {dth:>8.4f}")
    return 0
