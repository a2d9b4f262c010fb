"""Bad input and absurd requests, one row each: the real command, in this process, must exit 2
with one line on stderr that names the flag or file at fault, print no traceback, and write
nothing (the listing of every folder it could write to is the same before and after). Every
row is refused while the arguments and files are checked, before any simulation or training,
so the table runs in seconds."""

from __future__ import annotations

import json
import os
import re
import subprocess
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch

from components.config import REPO_ROOT
from orchestration.cli.main import main
from orchestration.cli.options import MAX_ERROR_CHARS

LEARN = ["--model", "mlp", "--strategy", "random", "--pool", "40", "--test", "10", "--initial", "8",
         "--rounds", "1", "--batch", "5", "--epochs", "1"]
PLAN = ["plan", "--task", "push_to_edge", "--model", "physics", "--sampler", "uniform"]


def _dataset(path: Path, n: int = 60, obj: str = "cracker_box", **change: object) -> Path:
    """A push dataset as parquet, with `change` applied: side=(row, value) puts a value in one
    row's side; offset="text" stores the offsets as text."""
    rng = np.random.default_rng(0)
    df = pd.DataFrame({"push_id": np.arange(n), "side": rng.integers(0, 4, n).astype(np.float64),
                       "offset": rng.uniform(-0.4, 0.4, n), "distance": rng.uniform(0, 0.3, n),
                       "start_x": 0.0, "start_y": 0.0, "start_theta": 0.0,
                       "dx": rng.normal(0, 0.01, n), "dy": rng.normal(0, 0.01, n), "dtheta": rng.normal(0, 0.01, n),
                       "status": "ok"})
    if "side" in change:
        row, value = change["side"]  # type: ignore[misc]
        df.loc[row, "side"] = value
    if change.get("offset") == "text":
        df["offset"] = df["offset"].map(lambda v: f"{v:.6f}")
    if change.get("status") == "int":
        df["status"] = 1
    table = pa.Table.from_pandas(df, preserve_index=False)
    meta = {b"activepusher": json.dumps({"format_version": 1, "object": obj}).encode()}
    pq.write_table(table.replace_schema_metadata(meta), path)
    return path


class _Pickled:
    """Not a tensor nor a plain value: torch refuses it with weights_only=True."""


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> Path:
    import trimesh

    d = tmp_path_factory.mktemp("inputs")
    _dataset(d / "good.parquet")
    _dataset(d / "text.parquet", offset="text")
    _dataset(d / "side35.parquet", side=(3, 3.5))
    _dataset(d / "side9.parquet", side=(3, 9))
    _dataset(d / "intstatus.parquet", status="int")
    torch.save({"format": "activepusher-model-1", "meta": _Pickled()}, d / "pickled.pt")
    (d / "plain.txt").write_text("a file where a folder is wanted\n")
    (d / "folder").mkdir()
    trimesh.creation.box([0.1, 0.08, 0.05]).export(d / "box.stl")
    _dataset(d / "mug.parquet", obj="mug")
    # configs no one should be able to feed the loader: 1 kB that expands to 9⁹ values, 40 kB of
    # nested brackets, Latin-1 text, a key given twice
    bomb = ["name: smoke", "objects: [cracker_box]", "a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    bomb += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 9)]
    (d / "bomb.yaml").write_text("\n".join(bomb) + "\n")
    (d / "nested.yaml").write_text("name: smoke\nobjects: " + "[" * 20_000 + "]" * 20_000 + "\n")
    (d / "latin1.yaml").write_bytes("name: smoke\ndescription: café\nobjects: [mug]\n".encode("latin-1"))
    (d / "twice.yaml").write_text("name: smoke\nobjects: [cracker_box]\nobjects: [mug]\n")
    (d / "list.jsonl").write_text("[1, 2]\n")
    return d


# (id, argv with {d} = the input files, {w} = the working folder outputs would go to, words the line names)
ROWS = [
    # 5: tracebacks, or work done before refusing
    ("learn-seed", ["learn", "--data", "{d}/good.parquet", *LEARN, "--seed", "-1", "--out", "{w}/l"], ["--seed -1"]),
    ("plan-seed", [*PLAN, "--seed", "-1", "--out", "{w}/p"], ["--seed -1"]),
    ("learn-text-column", ["learn", "--data", "{d}/text.parquet", *LEARN, "--out", "{w}/l"],
     ["text.parquet", "'offset'", "not numbers"]),
    ("compare-text-column", ["compare-physics", "--data", "{d}/text.parquet"], ["text.parquet", "'offset'"]),
    ("learn-int-status", ["learn", "--data", "{d}/intstatus.parquet", *LEARN, "--out", "{w}/l"],
     ["intstatus.parquet", "'status'"]),
    ("learn-out-under-a-file", ["learn", "--data", "{d}/good.parquet", *LEARN, "--out", "{d}/plain.txt/l"],
     ["--out", "plain.txt"]),
    ("learn-out-read-only", ["learn", "--data", "{d}/good.parquet", *LEARN, "--out", "{w}/ro/l"], ["--out", "not writable"]),
    ("plan-batch-size-absurd", [*PLAN, "--problems", "1", "--set", "planner.batch_size=1000000000000", "--out", "{w}/p"],
     ["planner.batch_size", "less than or equal to 1000000"]),
    ("sweep-planner-candidates-absurd", ["sweep", "smoke", "--backend", "local", "--dry-run", "--set", "data.dir={w}/data",
                                         "--results-dir", "{w}/res", "--set", "planning.planner.candidates=100000"],
     ["candidates", "less than or equal to 500"]),
    ("plan-out-is-a-file", [*PLAN, "--problems", "1", "--out", "{d}/plain.txt"], ["--out", "is a file"]),
    ("report-readme-without-its-markers", ["report", "smoke", "--readme", "--tracking-uri", "sqlite:///{w}/mlflow.db"],
     ["--readme", "reproduction table: `activepusher report smoke --readme`"]),
    ("plan-out-read-only", [*PLAN, "--problems", "1", "--out", "{w}/ro/p"], ["--out", "not writable"]),
    ("simulate-figure-under-a-file", ["simulate", "--object", "cracker_box", "--push", "0,0,0.1",
                                      "--figure", "{d}/plain.txt/f.png"], ["--figure", "plain.txt"]),
    ("simulate-figure-read-only", ["simulate", "--object", "cracker_box", "--push", "0,0,0.1",
                                   "--figure", "{w}/ro/f.png"], ["--figure", "not writable"]),
    ("learn-side-3.5", ["learn", "--data", "{d}/side35.parquet", *LEARN, "--out", "{w}/l"],
     ["side35.parquet", "side 3.5", "0, 1, 2, 3"]),
    ("learn-side-9", ["learn", "--data", "{d}/side9.parquet", *LEARN, "--out", "{w}/l"], ["side9.parquet", "side 9"]),
    # 6: nonsense that used to be accepted
    ("object-mass-inf", ["object", "add", "newbox", "--mesh", "{d}/box.stl", "--mass", "inf"], ["--mass", "finite"]),
    ("object-force-mass-inf", ["object", "add", "mybox", "--mesh", "{d}/box.stl", "--mass", "inf", "--force"],
     ["--mass", "finite"]),
    ("object-force-friction-nan", ["object", "add", "mybox", "--mesh", "{d}/box.stl", "--friction", "nan", "--force"],
     ["--friction", "finite"]),
    ("predict-c-ratio-nan", ["predict", "--object", "cracker_box", "--push", "0,0,0.1", "--c-ratio", "nan"],
     ["--c-ratio", "finite"]),
    ("predict-c-ratio-negative", ["predict", "--object", "cracker_box", "--push", "0,0,0.1", "--c-ratio", "-1"],
     ["--c-ratio", "greater than 0"]),
    ("compare-c-ratio-nan", ["compare-physics", "--data", "{d}/good.parquet", "--c-ratio", "nan"], ["--c-ratio"]),
    ("collect-out-name-too-long", ["collect", "--object", "cracker_box", "--n", "5", "--out", "{w}/" + "a" * 300 + "/c.parquet"],
     ["--out", "File name too long"]),
    ("collect-margin", ["collect", "--object", "cracker_box", "--n", "5", "--margin", "-1", "--out", "{w}/c.parquet"],
     ["--margin"]),
    ("sweep-data-dir-is-a-file", ["sweep", "smoke", "--backend", "local", "--dry-run", "--set", "data.dir={d}/plain.txt",
                                  "--results-dir", "{w}/res"], ["data.dir", "plain.txt", "not a folder"]),
    # 7: smaller
    ("learn-data-is-a-folder", ["learn", "--data", "{d}/folder", *LEARN, "--out", "{w}/l"], ["folder", "is a folder"]),
    ("object-mesh-is-a-folder", ["object", "add", "newbox", "--mesh", "{d}/folder"], ["--mesh", "is a folder"]),
    ("plan-model-is-a-folder", ["plan", "--task", "push_to_edge", "--model", "{d}/folder", "--sampler", "uniform",
                                "--out", "{w}/p"], ["checkpoint", "is a folder"]),
    ("plan-pickled-checkpoint", ["plan", "--task", "push_to_edge", "--model", "{d}/pickled.pt", "--sampler", "uniform",
                                 "--out", "{w}/p"], ["pickled.pt", "not an activepusher model checkpoint"]),
    ("learn-batch-0", ["learn", "--data", "{d}/good.parquet", *LEARN, "--batch", "0", "--out", "{w}/l"], ["--batch"]),
    ("learn-config-errors", ["learn", "--data", "{d}/good.parquet", *LEARN, "--set", "training.colour=1",
                             "--set", "training.lr=-1", "--out", "{w}/l"], ["training.colour", "training.lr"]),
    ("collect-timestep-nan", ["collect", "--object", "cracker_box", "--n", "5", "--set", "sim.timestep=nan",
                              "--out", "{w}/c.parquet"], ["sim.timestep", "finite number"]),
    ("plan-time-limit-nan", [*PLAN, "--time-limit", "nan", "--out", "{w}/p"], ["--time-limit", "finite"]),
    ("collect-workers-0", ["collect", "--object", "cracker_box", "--n", "5", "--workers", "0", "--out", "{w}/c.parquet"],
     ["--workers 0"]),
    ("simulate-obstacle-nan", ["simulate", "--object", "cracker_box", "--push", "0,0,0.1", "--obstacle", "0.3,0,nan",
                               "--figure", "{w}/f.png"], ["--obstacle 0.3,0,nan", "radius", "finite"]),
    ("ui-port", ["ui", "--port", "99999999"], ["--port 99999999", "65535"]),
    ("missing-flag", ["learn", "--model", "mlp"], ["--data", "--strategy"]),
    # 2: absurd sizes, refused up front with the estimate
    ("collect-a-billion", ["collect", "--object", "cracker_box", "--n", "1000000000", "--out", "{w}/c.parquet"],
     ["--n 1000000000", "days", "GB of disk", "free"]),
    ("collect-a-hundred-million", ["collect", "--object", "cracker_box", "--n", "100000000", "--out", "{w}/c.parquet"],
     ["--n 100000000", "days", "--allow-long"]),
    ("sweep-a-billion-pushes", ["sweep", "smoke", "--backend", "local", "--dry-run", "--set", "data.n_pool=1000000000",
                                "--set", "data.dir={w}/data", "--results-dir", "{w}/res"],
                               ["data.n_pool + data.n_test", "GB of disk", "days"]),
    ("sweep-a-billion-problems", ["sweep", "smoke", "--backend", "local", "--dry-run", "--set",
                                  "planning.problems=1000000000", "--set", "data.dir={w}/data", "--results-dir", "{w}/res"],
     ["planning.problems 1000000000", "memory"]),
    ("plan-a-billion", [*PLAN, "--problems", "1000000000", "--out", "{w}/p"], ["--problems 1000000000", "memory", "years"]),
    ("plan-a-million-anytime", [*PLAN, "--problems", "1000000", "--out", "{w}/p"], ["--problems 1000000", "--allow-long"]),
    # issue 28: every bench size through the same budget as collect's --n
    ("bench-sim-a-billion", ["bench", "sim", "--pushes", "1e9"], ["--pushes 1000000000", "years"]),
    ("bench-uncertainty-1e10", ["bench", "uncertainty", "--candidates", "1e10"], ["--candidates 10000000000", "memory"]),
    ("bench-bait-a-billion", ["bench", "bait", "--pool", "1e9"], ["--pool 1000000000", "memory"]),
    ("bench-bait-repeats", ["bench", "bait", "--repeats", "1e9"], ["--repeats 1000000000", "days"]),
    ("bench-plan-a-billion", ["bench", "plan", "--problems", "1e9"], ["--problems 1000000000", "days"]),
    ("bench-plan-train-size", ["bench", "plan", "--train-size", "1e7"], ["--train-size 10000000", "memory"]),
    ("bench-plan-anytime-1e9", ["bench", "plan", "--anytime", "1e9"], ["--anytime 1e+09", "years"]),
    ("bench-train-epochs-1e12", ["bench", "train", "--epochs", "1e12"], ["--epochs 1000000000000", "years"]),
    ("bench-train-seeds", ["bench", "train", "--seeds", "1e9"], ["--seeds 1000000000", "years"]),
    ("bench-horizon-a-billion", ["bench", "horizon", "--problems", "1e9"], ["--problems 1000000000", "years"]),
    ("bench-learning-a-billion-pushes", ["bench", "learning", "smoke", "--backend", "local", "--set",
                                         "data.n_pool=1000000000", "--set", "data.dir={w}/data"],
     ["data.n_pool + data.n_test", "days"]),
    # issue 28: every other bench flag, absurd or malformed
    ("bench-sim-pushes-0", ["bench", "sim", "--pushes", "0"], ["--pushes 0", "positive"]),
    ("bench-sim-alt-timestep-nan", ["bench", "sim", "--alt-timestep", "nan"], ["--alt-timestep", "finite"]),
    ("bench-sim-alt-timestep-tiny", ["bench", "sim", "--alt-timestep", "1e-9"], ["--alt-timestep 1e-09", "days"]),
    ("bench-uncertainty-threads", ["bench", "uncertainty", "--threads", "1000000"], ["--threads 1000000", "1024"]),
    ("bench-uncertainty-repeats-text", ["bench", "uncertainty", "--repeats", "many"], ["--repeats 'many'", "whole"]),
    ("bench-bait-batch-over-pool", ["bench", "bait", "--pool", "5", "--batch", "10"], ["--batch 10", "--pool 5"]),
    ("bench-plan-time-limit-inf", ["bench", "plan", "--time-limit", "inf"], ["--time-limit", "finite"]),
    ("bench-plan-anytime-negative", ["bench", "plan", "--anytime", "-1"], ["--anytime -1", "at least 0"]),
    ("bench-plan-seed", ["bench", "plan", "--seed", "1e20"], ["--seed 1e20", "4294967295"]),
    ("bench-horizon-time-limit-nan", ["bench", "horizon", "--time-limit", "nan"], ["--time-limit", "finite"]),
    ("bench-train-epochs-0", ["bench", "train", "--epochs", "0"], ["--epochs", "greater than 0"]),
    ("bench-figures-from-missing", ["bench", "figures", "--from", "{w}/none.jsonl"], ["--from", "not found"]),
    ("bench-figures-from-a-list", ["bench", "figures", "--from", "{d}/list.jsonl"], ["list.jsonl", "line 1"]),
    ("bench-figures-write-to-a-folder", ["bench", "figures", "--from", "{d}/list.jsonl", "--write", "--table",
                                        "{d}/folder"], ["--table", "is a folder"]),
    # issue 28: configs the YAML loader must refuse cheaply, in one line
    ("config-alias-bomb", ["config", "sweep", "{d}/bomb.yaml"], ["bomb.yaml", "line", "aliases"]),
    ("sweep-alias-bomb", ["sweep", "{d}/bomb.yaml", "--backend", "local", "--dry-run", "--results-dir", "{w}/res"],
     ["bomb.yaml", "aliases"]),
    ("config-nested-40kB", ["config", "sweep", "{d}/nested.yaml"], ["nested.yaml", "nest"]),
    ("config-latin-1", ["config", "sweep", "{d}/latin1.yaml"], ["latin1.yaml", "not UTF-8", "0xe9"]),
    ("config-key-twice", ["config", "sweep", "{d}/twice.yaml"], ["twice.yaml", "line 3", "'objects' appears twice"]),
    ("config-a-folder", ["config", "sweep", "{d}/folder"], ["folder"]),
    ("set-100kB-value", ["config", "sweep", "smoke", "--set", "learning.seeds=[" + ",".join(["1"] * 50_000) + "]"],
     ["learning.seeds", "characters)"]),
    ("set-alias-bomb", ["config", "sweep", "smoke", "--set",
                        "description=[&a [x,x,x,x,x,x,x,x,x,x], &b [*a,*a,*a,*a,*a,*a,*a,*a,*a,*a], "
                        "&c [*b,*b,*b,*b,*b,*b,*b,*b,*b,*b], &d [*c,*c,*c,*c,*c,*c,*c,*c,*c,*c], "
                        "&e [*d,*d,*d,*d,*d,*d,*d,*d,*d,*d], [*e,*e]]"], ["override", "aliases"]),
    ("set-key-twice", ["config", "object", "mug", "--set", "size_xy={{a: 1, a: 2}}"], ["'a' appears twice"]),
    # issue 28: every path flag through one output check
    ("collect-out-trailing-slash", ["collect", "--object", "cracker_box", "--n", "5", "--out", "{w}/new/"],
     ["--out", "new/ ends in /", "one file"]),
    ("collect-out-a-folder", ["collect", "--object", "cracker_box", "--n", "5", "--out", "{d}/folder"],
     ["--out", "is a folder, not a file"]),
    ("collect-out-under-a-file", ["collect", "--object", "cracker_box", "--n", "5", "--out", "{d}/plain.txt/c.parquet"],
     ["--out", "plain.txt is a file"]),
    ("collect-out-empty", ["collect", "--object", "cracker_box", "--n", "5", "--out", ""], ["--out is empty"]),
    ("collect-margin-nan", ["collect", "--object", "cracker_box", "--n", "5", "--margin", "nan", "--out",
                            "{w}/c.parquet"], ["--margin nan", "finite"]),
    ("simulate-video-a-folder", ["simulate", "--object", "cracker_box", "--push", "0,0,0.1", "--figure", "{w}/f.png",
                                 "--video", "{d}/folder"], ["--video", "is a folder"]),
    ("simulate-render-trailing-slash", ["simulate", "--object", "cracker_box", "--push", "0,0,0.1", "--figure",
                                        "{w}/f.png", "--render", "{w}/r/"], ["--render", "ends in /"]),
    ("simulate-bad-push-writes-no-mjcf", ["simulate", "--object", "cracker_box", "--push", "9,0,0.1", "--save-mjcf",
                                          "{w}/scene.xml", "--figure", "{w}/f.png"], ["side must be one of"]),
    ("simulate-start-nan-writes-no-mjcf", ["simulate", "--object", "cracker_box", "--push", "0,0,0.1", "--start",
                                           "0,0,nan", "--save-mjcf", "{w}/scene.xml", "--figure", "{w}/f.png"],
     ["start pose", "finite"]),
    ("object-mesh-missing", ["object", "add", "newbox", "--mesh", "{w}/none.stl"], ["--mesh", "not found"]),
    ("compare-data-missing", ["compare-physics", "--data", "{w}/none.parquet"], ["--data", "not found"]),
    # issue 28: silent nonsense
    ("compare-between-two-objects", ["compare-physics", "--data", "{d}/good.parquet", "--data", "{d}/mug.parquet",
                                     "--between"], ["--between", "'cracker_box'", "'mug'"]),
    ("predict-c-ratio-1e300", ["predict", "--object", "cracker_box", "--push", "0,0.2,0.1", "--c-ratio", "1e300"],
     ["--c-ratio = 1e+300", "less than or equal to 1"]),
    ("predict-c-ratio-1e100", ["predict", "--object", "cracker_box", "--push", "0,0.2,0.1", "--c-ratio", "1e100"],
     ["--c-ratio = 1e+100", "less than or equal to 1"]),
    ("compare-c-ratio-1e300", ["compare-physics", "--data", "{d}/good.parquet", "--c-ratio", "1e300"],
     ["--c-ratio = 1e+300", "less than or equal to 1"]),
    ("config-object-a-path", ["config", "object", "../sweeps/smoke"], ["unknown object '../sweeps/smoke'"]),
    ("bench-device-meta", ["bench", "train", "--device", "meta"], ["--device 'meta'", "cpu, cuda"]),
    ("object-mesh-a-device", ["object", "add", "newbox", "--mesh", "/dev/null"], ["--mesh", "not a regular file"]),
    ("collect-n-text", ["collect", "--object", "cracker_box", "--n", "lots", "--out", "{w}/c.parquet"],
     ["--n 'lots'", "whole number"]),
    ("collect-n-fraction", ["collect", "--object", "cracker_box", "--n", "2.5", "--out", "{w}/c.parquet"],
     ["--n '2.5'", "whole number"]),
    ("collect-n-5000-digits", ["collect", "--object", "cracker_box", "--n", "9" * 5000, "--out", "{w}/c.parquet"],
     ["--n", "characters)"]),
]

# the sweep's config sizes and types, and learn's rounds × epochs (refused before any data is read)
SWEEP = ["sweep", "smoke", "--backend", "local", "--dry-run", "--set", "data.dir={w}/data", "--results-dir", "{w}/res"]
SIZE_ROWS = [
    ("sweep-seed-1e20", [*SWEEP, "--set", "learning.seeds=[100000000000000000000]"], ["learning.seeds", "4294967295"]),
    ("sweep-name-dot-dot", [*SWEEP, "--set", "name=.."], ["name = '..'", "folder name"]),
    ("sweep-data-dir-empty", ["sweep", "smoke", "--backend", "local", "--dry-run", "--set", "data.dir=",
                              "--results-dir", "{w}/res"], ["data.dir", "empty"]),
    ("sweep-epochs-1e12", [*SWEEP, "--set", "learning.training.epochs=1000000000000"],
     ["learning.training.epochs 1000000000000", "years"]),
    ("sweep-a-billion-repetitions", [*SWEEP, "--set", "planning.repetitions=1000000000"],
     ["cells (planning.repetitions 1000000000)", "memory"]),
    ("learn-epochs-1e12", ["learn", "--data", "{d}/good.parquet", *LEARN, "--epochs", "1e12", "--out", "{w}/l"],
     ["--epochs 1000000000000", "years"]),
    ("learn-rounds-1e6", ["learn", "--data", "{d}/good.parquet", *LEARN, "--rounds", "1e6", "--pool", "6000000",
                          "--out", "{w}/l"], ["--rounds 1000000", "days"]),
]


def _listing(*roots: Path) -> dict[str, tuple[int, int]]:
    """Every file and folder under the roots, with its size and modification time."""
    out = {}
    for root in roots:
        for p in [root, *root.rglob("*")]:
            st = p.stat()
            out[str(p)] = (st.st_size if p.is_file() else -1, st.st_mtime_ns)
    return out


def _read_only(folder: Path) -> bool:
    """Make `folder` unwritable, for root too (chmod does not stop root; the immutable attribute
    does); False where neither works."""
    folder.chmod(0o555)
    if os.geteuid() != 0:
        return True
    return subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode == 0


@pytest.fixture
def workdir(tmp_path, monkeypatch) -> Iterator[Path]:
    """Outputs land here, and so would any object `object add` wrote (a copy of the YCB configs
    and one object made by `object add` that a bad --force must leave alone); `ro/` is read-only."""
    import shutil

    objects, assets = tmp_path / "objects", tmp_path / "assets"
    shutil.copytree(REPO_ROOT / "configs" / "objects", objects)
    (objects / "mybox.yaml").write_text("name: mybox\nsize_xy: [0.1, 0.08]\nheight: 0.05\nmass: 0.2\n"
                                        "geometry: mesh\nmesh: {folder: mybox}\n")
    (assets / "mybox").mkdir(parents=True)
    (assets / "mybox" / "visual.obj").write_text("# the good object's mesh\n")
    (tmp_path / "ro").mkdir()
    read_only = _read_only(tmp_path / "ro")
    monkeypatch.setenv("ACTIVEPUSHER_OBJECTS_DIR", str(objects))
    monkeypatch.setenv("ACTIVEPUSHER_ASSETS_DIR", str(assets))
    monkeypatch.chdir(tmp_path)
    try:
        yield tmp_path
    finally:
        if read_only and os.geteuid() == 0:
            subprocess.run(["chattr", "-i", str(tmp_path / "ro")], check=True)


def _refused(argv: list[str], words: list[str], roots: tuple[Path, ...], capsys) -> None:
    """`argv` exits 2 with one short line naming `words`, no traceback, nothing written under `roots`."""
    before = _listing(*roots)
    rc = main(argv)
    out, err = capsys.readouterr()
    err = err.strip()
    assert rc == 2, (out, err)
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert re.match(rf"activepusher {argv[0]}( [a-z]+)?: error: ", err), err  # `bench sim`'s parser names its target
    assert len(err) <= MAX_ERROR_CHARS + 100, f"{len(err)} characters: {err[:300]}"
    for w in words:
        assert w in err, (w, err)
    assert "\x1b" not in err and "weights_only" not in err and "np.int64" not in err and "np.float64" not in err, err
    assert _listing(*roots) == before


ALL_ROWS = [pytest.param(a, w, id=i) for i, a, w in ROWS + SIZE_ROWS]


@pytest.mark.parametrize("argv, words", ALL_ROWS)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(files, workdir, capsys, argv, words) -> None:
    if "{w}/ro/" in " ".join(argv) and os.access(workdir / "ro", os.W_OK):
        pytest.skip("no way to make a folder read-only for this user here")
    _refused([a.format(d=files, w=workdir) for a in argv], words, (files, workdir), capsys)


@pytest.mark.parametrize("where", ["ACTIVEPUSHER_ASSETS_DIR", "ACTIVEPUSHER_OBJECTS_DIR"])
def test_object_add_refuses_a_place_it_cannot_write_before_writing_anything(files, workdir, capsys, monkeypatch,
                                                                            where) -> None:
    """Its assets or its config under a file: refused before CoACD and before the other is written."""
    monkeypatch.setenv(where, str(files / "plain.txt" / "inside"))
    _refused(["object", "add", "newbox", "--mesh", str(files / "box.stl")], ["plain.txt is a file"],
             (files, workdir), capsys)


def test_allow_long_lifts_the_time_bound_only() -> None:
    from components import budget

    week = budget.LONG_RUN_SECONDS
    with pytest.raises(budget.TooLargeError, match="--allow-long"):
        budget.check(budget.Estimate("--n 9", seconds=2 * week, basis="b"))
    budget.check(budget.Estimate("--n 9", seconds=2 * week, basis="b"), allow_long=True)
    with pytest.raises(budget.TooLargeError, match="memory"):
        budget.check(budget.Estimate("--n 9", memory_bytes=1e18), allow_long=True)
    with pytest.raises(budget.TooLargeError, match="disk"):
        budget.check(budget.Estimate("--n 9", disk_bytes=1e18), out=".", allow_long=True)


def test_a_collection_estimate_scales_with_workers_and_timestep() -> None:
    from components import budget

    one = budget.collect_estimate("--n", 1000, workers=1)
    assert one.seconds == pytest.approx(1000 * budget.PUSH_SECONDS)
    assert budget.collect_estimate("--n", 1000, workers=4).seconds == pytest.approx(one.seconds / 4)
    assert budget.collect_estimate("--n", 1000, workers=1, timestep=0.001).seconds == pytest.approx(2 * one.seconds)
    assert one.disk_bytes == pytest.approx(1000 * budget.PUSH_ROW_BYTES * budget.COLLECT_DISK_COPIES)


def test_a_learning_estimate_counts_every_fit_of_every_round() -> None:
    from components import budget

    initial, rounds, batch, epochs, train_batch = 10, 9, 10, 1000, 20
    pushes = sum(initial + r * batch for r in range(rounds + 1))  # labelled at each fit: 10, 20, …, 100
    est = budget.learning_estimate("x", 4, initial, rounds, batch, epochs, train_batch, workers=2)
    assert est.seconds == pytest.approx(4 * epochs * pushes / train_batch * budget.TRAIN_STEP_SECONDS / 2)
    # the paper's schedule is far inside a week; a million rounds is not
    budget.check(est)
    with pytest.raises(budget.TooLargeError, match="more than 7 days"):
        budget.check(budget.learning_estimate("--rounds 1000000", 1, initial, 10**6, batch, epochs, train_batch))


def test_a_command_without_allow_long_does_not_offer_it() -> None:
    from components import budget

    week = budget.LONG_RUN_SECONDS
    parts = [budget.Estimate("", seconds=week, basis="a"), budget.Estimate("", seconds=week, memory_bytes=8, basis="b")]
    both = budget.combine("--n 9", *parts)
    assert both.seconds == 2 * week and both.memory_bytes == 8 and both.basis == "a; b"
    with pytest.raises(budget.TooLargeError) as e:
        budget.check(both, allow_long=None)
    assert "--allow-long" not in str(e.value) and "ask for fewer" in str(e.value)


def test_whole_number_flags_take_scientific_notation_and_outputs_keep_their_trailing_slash(tmp_path) -> None:
    import argparse

    from components import paths
    from orchestration.cli import options

    assert options.count("--n")("1e6") == 1_000_000 and options.count("--n")("12") == 12
    for bad in ("2.5", "1e400", "nan", "x"):
        with pytest.raises(argparse.ArgumentTypeError, match="whole number"):
            options.count("--n")(bad)
    assert paths.check_output(f"{tmp_path}/new/", "--out", folder=True) == tmp_path / "new"  # a folder: fine
    with pytest.raises(paths.PathError, match="ends in /"):
        paths.check_output(f"{tmp_path}/new/", "--out", folder=False)
    assert not (tmp_path / "new").exists()


def test_a_billion_cells_are_refused_before_they_are_expanded() -> None:
    from components import budget

    budget.check(budget.cells_estimate("paper", 288))
    with pytest.raises(budget.TooLargeError, match="1e\\+09 cells"):
        budget.check(budget.cells_estimate("planning.repetitions 1000000000", 1e9))
