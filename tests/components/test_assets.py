"""The object assets: every MJCF loads, the YCB meshes have the extents and frames their configs
say, pushes move a mesh object the way they move its primitive model, and `object add` turns a
mesh made here into an object that collects, learns and plans end to end."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from components.config import REPO_ROOT, ConfigError
from components.objects import assets_dir, load_object
from components.simulation import PushSimulator
from components.simulation.mjcf import object_mjcf_text
from orchestration.cli.main import main

YCB = ["banana", "cracker_box", "mug", "mustard_bottle"]
REPO_ASSETS = REPO_ROOT / "assets"


@pytest.mark.parametrize("path", sorted(REPO_ASSETS.rglob("*.xml")), ids=lambda p: str(p.relative_to(REPO_ASSETS)))
def test_every_mjcf_under_assets_loads_in_mujoco(path):
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.ngeom >= 1


@pytest.mark.parametrize("name", YCB)
def test_committed_object_mjcf_is_what_its_config_writes(name):
    obj = load_object(name)
    assert (obj.mesh.path() / obj.mesh.mjcf).read_text() == object_mjcf_text(obj)


def _world_vertices(sim: PushSimulator) -> np.ndarray:
    m, d = sim.model, sim.data
    out = []
    for g in range(m.ngeom):
        if m.geom_bodyid[g] == sim.index.obj_body and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            k = m.geom_dataid[g]
            v = m.mesh_vert[m.mesh_vertadr[k]: m.mesh_vertadr[k] + m.mesh_vertnum[k]]
            out.append(v @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g])
    return np.concatenate(out)


@pytest.mark.parametrize("name", YCB)
def test_mesh_object_extents_frame_and_mass_in_the_compiled_model(name):
    obj = load_object(name)
    assert obj.geometry == "mesh"
    sim = PushSimulator(obj)
    sim.place(np.zeros(3))
    v = _world_vertices(sim)
    lo, hi = v.min(0), v.max(0)
    np.testing.assert_allclose(hi - lo, [*obj.size_xy, obj.height], atol=2e-3)  # measured vs config
    np.testing.assert_allclose((hi + lo)[:2] / 2, 0.0, atol=1e-4)  # origin at the footprint box centre
    assert lo[2] == pytest.approx(0.0, abs=1e-4)  # resting on the table top
    body = sim.index.obj_body
    assert sim.model.body_mass[body] == pytest.approx(obj.mass)
    np.testing.assert_allclose(sim.model.body_ipos[body], obj.com(), atol=2e-4)  # MuJoCo's inertia = ours


def test_a_size_that_disagrees_with_the_mesh_is_a_clear_error():
    with pytest.raises(ConfigError, match=r"collision mesh .* spans .* size_xy"):
        load_object("cracker_box", ["size_xy=[0.2, 0.3]"])
    assert load_object("cracker_box", ["geometry=primitives", "size_xy=[0.2, 0.3]"]).size_xy == (0.2, 0.3)


def test_mesh_mustard_bottle_mass_sits_where_the_mesh_puts_it():
    # uniform density over the pieces: towards the wide body end (-y), as the authors' point
    # inertial at the mesh origin was; so a centred push on +x turns it counter-clockwise
    obj = load_object("mustard_bottle")
    assert -0.02 < obj.com()[1] < -0.012
    r = PushSimulator(obj).push(np.zeros(3), np.array([0, 0.0, 0.1]))
    assert r.ok and r.delta[2] > 0.05


@pytest.fixture(scope="module")
def paired_sims():
    return {(n, g): PushSimulator(load_object(n, [f"geometry={g}"])) for n in YCB for g in ("mesh", "primitives")}


def contact_depth(obj, side: int, offset: float) -> float:
    """How far inside its bounding face the rod's line (seen from above) first meets the object's
    outline: ~0 where the object fills its box there, large at a banana's curved tip or past the
    mustard bottle's narrow cap, where the contact normal is no longer the face's."""
    from components.push import contact_point, face_frame
    from components.simulation.figures import outlines

    n, t, _, _ = face_frame(np.array(float(side)), obj.size_xy)
    c = contact_point(np.array([side, offset, 0.0]), obj.size_xy)
    best = -np.inf
    for ring in outlines(obj):
        q = ring - c
        u, w = q @ t, q @ n  # along the face, along the outward normal
        for k in range(len(ring)):
            u0, u1, w0, w1 = u[k], u[k - 1], w[k], w[k - 1]
            if (u0 - 0) * (u1 - 0) <= 0 and u0 != u1:
                best = max(best, w0 + (w1 - w0) * (0 - u0) / (u1 - u0))
    return -best


@pytest.mark.parametrize("name", YCB)
def test_each_side_moves_the_mesh_object_as_it_moves_the_primitive_model(paired_sims, name):
    """Direction: every side. Turn sign: on the two long faces (sides 0 and 2: every object here is
    longer along y), and on a short face where the object fills its box across the offsets; a
    banana's curved tip or the mustard bottle's cap end is met at a slant, and there the mesh and
    the primitive legitimately differ."""
    long_faces = (0, 2) if paired_sims[name, "mesh"].obj.size_xy[1] >= paired_sims[name, "mesh"].obj.size_xy[0] else (1, 3)
    checked = 0
    for side in range(4):
        normal = np.array([np.cos(side * np.pi / 2), np.sin(side * np.pi / 2)])
        moves = {}
        for g in ("mesh", "primitives"):
            r = paired_sims[name, g].push(np.zeros(3), np.array([side, 0.0, 0.08]))
            assert r.ok, (name, g, side, r.status)
            moves[g] = r.delta[:2]
            assert moves[g] @ -normal > 0.01, (name, g, side, r.delta)  # along the inward normal
        objs = {g: paired_sims[name, g].obj for g in ("mesh", "primitives")}
        filled = max(contact_depth(o, side, off) for o in objs.values() for off in (-0.3, 0.3)) <= 0.003
        if side not in long_faces and not filled:
            continue  # a slanted tip: both move inwards (checked above), their sideways slip differs
        cos = moves["mesh"] @ moves["primitives"] / np.linalg.norm(moves["mesh"]) / np.linalg.norm(moves["primitives"])
        assert cos > 0.9, (name, side, moves)
        for offset in (-0.3, 0.3):
            turns = [paired_sims[name, g].push(np.zeros(3), np.array([side, offset, 0.1])).delta[2] for g in objs]
            # contact at +offset (counter-clockwise along the face from its centre) turns the
            # object counter-clockwise, on every side, for both shapes
            assert np.sign(turns[0]) == np.sign(turns[1]) == np.sign(offset), (name, side, offset, turns)
            checked += 1
    assert checked >= 4


# ---------------------------------------------------------------- bring your own object

def l_prism(arm: float = 0.12, width: float = 0.04, height: float = 0.05):
    """An L-shaped prism (watertight), its corner at the origin: a non-convex test object."""
    import trimesh

    poly = np.array([(0, 0), (arm, 0), (arm, width), (width, width), (width, arm), (0, arm)], float)
    n = len(poly)
    v = np.concatenate([np.c_[poly, np.zeros(n)], np.c_[poly, np.full(n, height)]])
    caps = [(0, i, i + 1) for i in range(1, n - 1)]  # a fan from the corner sees the whole L
    faces = [(a, c, b) for a, b, c in caps] + [(a + n, b + n, c + n) for a, b, c in caps]
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j, j + n), (i, j + n, i + n)]
    return trimesh.Trimesh(v, np.array(faces), process=True)


@pytest.fixture
def user_dirs(tmp_path, monkeypatch):
    """`object add` writes into these instead of the repository's assets/ and configs/objects/;
    the YCB configs are copied so the built-in objects stay known (their meshes are found in the
    repository's assets/)."""
    import shutil

    objects = tmp_path / "objects"
    shutil.copytree(REPO_ROOT / "configs" / "objects", objects)
    monkeypatch.setenv("ACTIVEPUSHER_OBJECTS_DIR", str(objects))
    monkeypatch.setenv("ACTIVEPUSHER_ASSETS_DIR", str(tmp_path / "assets"))
    return tmp_path


def test_object_add_makes_an_object_that_collects_learns_and_plans(user_dirs, tmp_path, capsys):
    mesh = tmp_path / "l.stl"
    l_prism().export(mesh)
    assert main(["object", "add", "lblock", "--mesh", str(mesh), "--mass", "0.3", "--friction", "0.3"]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith("object lblock: 0.1200 x 0.1200 x 0.0500 m, 0.3 kg") and "convex pieces" in line
    obj = load_object("lblock")
    assert obj.geometry == "mesh" and obj.friction == 0.3
    assert len(obj.mesh_pieces()) >= 2  # an L is not convex: CoACD splits it
    lo, hi = obj.bounds()
    np.testing.assert_allclose(hi - lo, [0.12, 0.12, 0.05], atol=1e-3)
    np.testing.assert_allclose((hi + lo) / 2, 0.0, atol=1e-6)
    # the L's mass sits towards its corner, in one quarter of its box (which one: the yaw chosen)
    assert np.all(np.abs(obj.com()[:2]) > 0.01)
    sim = PushSimulator(obj)
    sim.place(np.zeros(3))
    np.testing.assert_allclose(np.ptp(_world_vertices(sim), axis=0), [0.12, 0.12, 0.05], atol=1e-3)

    data = tmp_path / "lblock.parquet"
    assert main(["collect", "--object", "lblock", "--n", "40", "--seed", "0", "--out", str(data), "--quiet"]) == 0
    assert "40 pushes" in capsys.readouterr().out
    out = tmp_path / "learn"
    assert main(["learn", "--data", str(data), "--model", "residual", "--strategy", "bait", "--seed", "0",
                 "--rounds", "1", "--batch", "4", "--initial", "8", "--pool", "28", "--test", "8", "--epochs", "20",
                 "--out", str(out)]) == 0
    assert "lblock: residual/bait" in capsys.readouterr().out
    plan_out = tmp_path / "plan"
    assert main(["plan", "--task", "push_to_region", "--object", "lblock", "--model", str(out / "checkpoints" / "n12.pt"),
                 "--sampler", "active", "--problems", "1", "--seed", "0", "--time-limit", "0.5", "--mode", "first",
                 "--set", "planner.batch_size=500", "--out", str(plan_out), "--no-figures"]) == 0
    import pandas as pd

    df = pd.read_csv(plan_out / "results.csv")
    assert len(df) == 1 and np.isfinite(df["planning_time"]).all()


def _bad_meshes(tmp_path: Path) -> dict[str, Path]:
    import trimesh

    open_box = trimesh.creation.box([0.1, 0.1, 0.05])
    open_box.update_faces(np.arange(len(open_box.faces)) != 0)  # drop one triangle: a hole
    flat = trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0]], [[0, 1, 2], [1, 3, 2]], process=False)
    paths = {"open": tmp_path / "open.stl", "flat": tmp_path / "flat.stl", "huge": tmp_path / "huge.stl",
             "garbage": tmp_path / "garbage.obj", "thin": tmp_path / "thin.stl"}
    open_box.export(paths["open"])
    flat.export(paths["flat"])
    trimesh.creation.box([1.0, 0.6, 0.05]).export(paths["huge"])
    trimesh.creation.box([0.1, 0.1, 0.001]).export(paths["thin"])
    paths["garbage"].write_bytes(b"\x00\x01 not a mesh \xff" * 10)
    return paths


@pytest.mark.parametrize("case, extra, words", [
    ("missing", [], "no such file"),
    ("garbage", [], "--mesh"),
    ("open", [], "not watertight"),
    ("flat", [], "--mesh"),
    ("thin", [], "degenerate"),
    ("huge", [], "too large for the"),
    ("good", ["--mass", "0"], "--mass 0.0: must be positive"),
    ("good", ["--mass", "-1"], "must be positive"),
    ("exists", [], "already exists"),
])
def test_object_add_bad_input_is_one_line_exit_2_and_writes_nothing(user_dirs, tmp_path, capsys, case, extra, words):
    paths = _bad_meshes(tmp_path)
    good = tmp_path / "good.stl"
    l_prism().export(good)
    paths.update(good=good, missing=tmp_path / "nope.stl", exists=good)
    name = "banana" if case == "exists" else "newobj"
    before = sorted(p.relative_to(tmp_path) for p in (tmp_path / "objects").rglob("*")) + \
        sorted(p.relative_to(tmp_path) for p in assets_dir().rglob("*"))
    assert main(["object", "add", name, "--mesh", str(paths[case]), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err, err
    after = sorted(p.relative_to(tmp_path) for p in (tmp_path / "objects").rglob("*")) + \
        sorted(p.relative_to(tmp_path) for p in assets_dir().rglob("*"))
    assert after == before


def test_object_add_force_overwrites(user_dirs, tmp_path, capsys):
    mesh = tmp_path / "l.stl"
    l_prism().export(mesh)
    assert main(["object", "add", "lblock", "--mesh", str(mesh), "--mass", "0.3"]) == 0
    assert main(["object", "add", "lblock", "--mesh", str(mesh), "--mass", "0.5"]) == 2
    assert main(["object", "add", "lblock", "--mesh", str(mesh), "--mass", "0.5", "--force"]) == 0
    assert load_object("lblock").mass == 0.5


def test_render_shows_the_textured_mesh(tmp_path, capsys):
    from PIL import Image

    from components.simulation.video import RenderingUnavailable, find_offscreen_gl

    try:
        find_offscreen_gl()
    except RenderingUnavailable as e:
        pytest.skip(str(e))
    png = tmp_path / "box.png"
    assert main(["simulate", "--object", "cracker_box", "--push", "1,0.2,0.1", "--render", str(png),
                 "--figure", str(tmp_path / "fig.png")]) == 0
    rgb = np.asarray(Image.open(png).convert("RGB")).astype(int)
    # the Cheez-It box's printed red (the primitive box is a flat orange, green channel ~140)
    red = (rgb[..., 0] > 150) & (rgb[..., 1] < 80) & (rgb[..., 2] < 80)
    assert red.mean() > 0.01
