"""`activepusher simulate`: run pushes in MuJoCo from a start pose, print what was measured and
save a top-down figure (and, where offscreen rendering works, a short video)."""

from __future__ import annotations

import argparse

import numpy as np

from components import paths
from components import push as push_mod
from components.config import ConfigError, validate
from components.objects import known_objects, load_object
from components.push import InvalidPushError
from components.scene import ObstacleConfig
from orchestration.cli import options


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="run pushes (a sequence) in MuJoCo; print the effects, save a figure/video")
    p.add_argument("--object", required=True, help=f"one of {', '.join(known_objects())}")
    p.add_argument("--start", default="0,0,0", metavar="X,Y,THETA", help="start pose in the table frame")
    p.add_argument("--push", action="append", required=True, metavar="SIDE,OFFSET,DISTANCE",
                   help="a push (repeat for a sequence, each from the pose the previous one left)")
    p.add_argument("--obstacle", action="append", default=[], metavar="X,Y[,RADIUS]", help="a cylinder obstacle")
    p.add_argument("--figure", type=options.output("--figure"), default=None,
                   help="top-down figure (default results/figures/OBJECT-sim.png)")
    p.add_argument("--video", type=options.output("--video"), default=None,
                   help="animated GIF of the first push (needs offscreen GL); "
                   "a mesh object shows its textured visual mesh")
    p.add_argument("--render", type=options.output("--render"), default=None,
                   help="PNG rendered by MuJoCo (textured meshes) of the object at rest after the first push")
    p.add_argument("--save-mjcf", type=options.output("--save-mjcf"), default=None,
                   help="also write the composed scene as MJCF XML (for the MuJoCo viewer)")
    p.set_defaults(func=run)


def _numbers(text: str, what: str, n: tuple[int, ...], err: type[Exception]) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise err(f"{what} {text!r}: expected {' or '.join(map(str, n))} comma-separated numbers") from None
    if len(vals) not in n:
        raise err(f"{what} {text!r}: expected {' or '.join(map(str, n))} comma-separated numbers")
    return vals


def run(args: argparse.Namespace) -> int:
    obj = load_object(args.object)
    start = np.array(_numbers(args.start, "--start", (3,), ConfigError))
    pushes = np.array([_numbers(t, "--push", (3,), InvalidPushError) for t in args.push])
    obstacles = [validate(ObstacleConfig, dict(zip(("x", "y", "radius"), _numbers(t, "--obstacle", (2, 3), ConfigError))),
                          f"--obstacle {t}") for t in args.obstacle]
    fig_path = args.figure or paths.figure_path(obj.name)
    for flag, target in (("--figure", fig_path), ("--video", args.video), ("--render", args.render),
                         ("--save-mjcf", args.save_mjcf)):
        if target is not None:
            paths.check_output(target, flag, folder=False)  # before any simulation
    from components.simulation import PushSimulator
    from components.simulation.figures import plot_push, plot_sequence

    sim = PushSimulator(obj, obstacles=obstacles)
    pushes, start = push_mod.validate(pushes), sim.check_start_pose(start)  # before the MJCF is written
    if args.save_mjcf:
        from components.simulation.scene import build_spec

        args.save_mjcf.parent.mkdir(parents=True, exist_ok=True)
        args.save_mjcf.write_text(build_spec(obj, sim.table, obstacles, sim.sim).to_xml())
        print(f"scene MJCF: {args.save_mjcf}")
    seq = sim.execute_sequence(start, pushes)  # validates pushes and start pose first
    print(f"{'#':>2} {'side':>4} {'offset':>7} {'dist':>6} | {'dx':>8} {'dy':>8} {'dθ':>8} | status      obstacle")
    for k, r in enumerate(seq.results):
        print(f"{k:>2} {int(r.u[0]):>4} {r.u[1]:>7.3f} {r.u[2]:>6.3f} | {r.delta[0]:>8.4f} {r.delta[1]:>8.4f} "
              f"{r.delta[2]:>8.4f} | {r.status:<11} {'hit' if r.hit_obstacle else '-'}")
    if seq.stopped_early:
        print(f"stopped after push {seq.n_executed - 1}: {seq.statuses[seq.n_executed - 1]}")
    if len(pushes) == 1:
        fig = plot_push(seq.results[0], obj, sim.table, obstacles)
    else:
        fig = plot_sequence(seq, obj, sim.table, obstacles)
    fig_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(fig_path, dpi=120)
    print(f"figure: {fig_path}")
    if args.video or args.render:
        from components.simulation.video import RenderingUnavailable, save_push_video

        try:
            path, gl = save_push_video(obj, sim.table, obstacles, sim.sim, start, pushes[0], args.video, args.render)
            for what, p in (("video", path), ("render", args.render)):
                if p:
                    print(f"{what}: {p} (MUJOCO_GL={gl})")
        except RenderingUnavailable as e:
            print(f"video: {e}")
    return 0
