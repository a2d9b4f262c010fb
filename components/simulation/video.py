"""A short video (animated GIF, written with Pillow: no ffmpeg needed) of one push, rendered
offscreen by MuJoCo. Offscreen GL (EGL or OSMesa) is probed in a child process first, because a
missing GL stack can abort the interpreter rather than raise."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from components.errors import ActivePusherError

if TYPE_CHECKING:  # for the annotations only: `_main` imports them where it builds the simulator
    from components.objects import ObjectConfig
    from components.scene import ObstacleConfig, TableConfig
    from components.simulation.config import SimConfig
    from components.simulation.simulator import PushSimulator

_PROBE = (
    "import mujoco\n"
    "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"0.1\"/></worldbody></mujoco>')\n"
    "r = mujoco.Renderer(m, 32, 32); d = mujoco.MjData(m); mujoco.mj_forward(m, d)\n"
    "r.update_scene(d); r.render()\n"
)


class RenderingUnavailable(ActivePusherError, RuntimeError):
    """Offscreen rendering does not work here; the message says what was tried."""


def find_offscreen_gl() -> str:
    """The MUJOCO_GL backend that renders offscreen here ('egl' or 'osmesa'), or raise."""
    tried = []
    candidates = [os.environ["MUJOCO_GL"]] if os.environ.get("MUJOCO_GL") else ["egl", "osmesa"]
    for gl in candidates:
        env = {**os.environ, "MUJOCO_GL": gl, "PYOPENGL_PLATFORM": gl}
        try:
            p = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=60)
        except subprocess.TimeoutExpired:
            tried.append(f"{gl}: timed out")
            continue
        if p.returncode == 0:
            return gl
        last = (p.stderr.strip().splitlines() or [f"exit code {p.returncode}"])[-1]
        tried.append(f"{gl}: {last}")
    raise RenderingUnavailable("offscreen MuJoCo rendering is not available (" + "; ".join(tried) + "); video skipped")


def render_push_video(sim: PushSimulator, start_pose: np.ndarray, u: np.ndarray, path: str | Path | None, fps: int = 25,
                      size: tuple[int, int] = (480, 360), snapshot: str | Path | None = None) -> Path | None:
    """Replay push u from start_pose in `sim` (a PushSimulator built with visual=True, so a mesh
    object shows its textured visual mesh), rendering frames from above at an angle, and save them
    as an animated GIF at `path` and/or the last frame (the object at rest) as a PNG `snapshot`.
    MUJOCO_GL must already name a working backend (see find_offscreen_gl) before mujoco creates
    its first GL context."""
    from PIL import Image

    result = sim.push(start_pose, u)
    s = sim.sim
    p0, ref, vel = sim.reference_path(result.start_pose, result.u)
    sim.place(result.start_pose, pusher_xy=p0)
    m, d = sim.model, sim.data
    ctrl = np.concatenate([ref + (s.pusher_kv / s.pusher_kp) * vel,
                           np.repeat(ref[-1:], int(round(result.settle_time / s.timestep)), axis=0)])
    every = max(1, int(round(1.0 / (fps * s.timestep))))
    cam = mujoco.MjvCamera()
    cam.lookat[:] = [result.start_pose[0], result.start_pose[1], 0.0]
    cam.distance, cam.elevation, cam.azimuth = 0.9, -60.0, 90.0
    frames = []
    with mujoco.Renderer(m, size[1], size[0]) as renderer:
        for k in range(len(ctrl)):
            d.ctrl[:] = ctrl[k]
            mujoco.mj_step(m, d)
            if path is not None and k % every == 0 or k == len(ctrl) - 1:  # a snapshot needs only the last
                renderer.update_scene(d, camera=cam)
                frames.append(Image.fromarray(renderer.render()))
    if snapshot is not None:
        Path(snapshot).parent.mkdir(parents=True, exist_ok=True)
        frames[-1].save(snapshot)
    if path is None:
        return None
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(out, save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0)
    return out


def save_push_video(obj: ObjectConfig, table: TableConfig, obstacles: Sequence[ObstacleConfig], sim_config: SimConfig,
                    start_pose: np.ndarray, u: np.ndarray, path: str | Path | None,
                    snapshot: str | Path | None = None) -> tuple[Path | None, str]:
    """Render push u as a GIF (and/or a PNG of its end) in a child process with a working
    MUJOCO_GL (GL is chosen when mujoco is first imported, so this process cannot switch it).
    Returns (path, backend)."""
    gl = find_offscreen_gl()
    job = {"obj": obj.model_dump(mode="json"), "table": table.model_dump(mode="json"),
           "obstacles": [o.model_dump(mode="json") for o in obstacles], "sim": sim_config.model_dump(mode="json"),
           "start": list(map(float, start_pose)), "u": list(map(float, u)),
           "path": None if path is None else str(path), "snapshot": None if snapshot is None else str(snapshot)}
    env = {**os.environ, "MUJOCO_GL": gl, "PYOPENGL_PLATFORM": gl}
    p = subprocess.run([sys.executable, "-m", "components.simulation.video", json.dumps(job)], env=env,
                       capture_output=True, text=True, timeout=600)
    if p.returncode != 0:
        raise RenderingUnavailable(f"rendering with MUJOCO_GL={gl} failed: {(p.stderr.strip().splitlines() or ['?'])[-1]}")
    return (None if path is None else Path(path)), gl


def _main(arg: str) -> None:
    from components.objects import ObjectConfig
    from components.scene import ObstacleConfig, TableConfig
    from components.simulation.config import SimConfig
    from components.simulation.simulator import PushSimulator

    job = json.loads(arg)
    sim = PushSimulator(ObjectConfig.model_validate(job["obj"]), TableConfig.model_validate(job["table"]),
                        [ObstacleConfig.model_validate(o) for o in job["obstacles"]], SimConfig.model_validate(job["sim"]),
                        visual=True)  # the textured visual mesh of a mesh object
    render_push_video(sim, np.array(job["start"]), np.array(job["u"]), job["path"], snapshot=job["snapshot"])


if __name__ == "__main__":
    _main(sys.argv[1])
