"""Corrupt or truncated parquet datasets and junk checkpoints: each command that reads one says so
in one line naming the file, exits 2, prints no traceback and writes nothing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from components import dataset as ds
from orchestration.cli.main import main


def _dataset(path: Path, n: int = 40) -> Path:
    rng = np.random.default_rng(0)
    df = pd.DataFrame({"push_id": np.arange(n), "side": rng.integers(0, 4, n).astype(np.int8),
                       "offset": rng.uniform(-0.4, 0.4, n), "distance": rng.uniform(0, 0.3, n),
                       "start_x": 0.0, "start_y": 0.0, "start_theta": 0.0,
                       "dx": rng.normal(size=n), "dy": rng.normal(size=n), "dtheta": rng.normal(size=n),
                       "status": "ok"})
    return ds.write(df, path, {"object": "cracker_box"})


@pytest.fixture(scope="module")
def bad(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("bad")
    good = _dataset(d / "good.parquet")
    blob = good.read_bytes()
    (d / "truncated.parquet").write_bytes(blob[: len(blob) // 2])
    (d / "garbage.parquet").write_bytes(b"not a parquet file at all\n" * 20)
    (d / "junk.pt").write_bytes(np.random.default_rng(1).bytes(2048))
    torch.save({"format": "activepusher-model-1"}, d / "hollow.pt")  # the right tag, nothing inside (KeyError)
    torch.save({"weights": [1, 2, 3]}, d / "foreign.pt")
    return {p.stem: p for p in d.iterdir()}


def _one_clear_line(capsys, path: Path) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    assert str(path) in err, err
    return err


@pytest.mark.parametrize("name", ["truncated", "garbage"])
def test_learn_on_a_corrupt_dataset(bad, name, tmp_path, capsys) -> None:
    out = tmp_path / "out"
    rc = main(["learn", "--data", str(bad[name]), "--model", "mlp", "--strategy", "random", "--seed", "0",
               "--out", str(out)])
    assert rc == 2
    assert "corrupt or truncated" in _one_clear_line(capsys, bad[name])
    assert not out.exists()


@pytest.mark.parametrize("name", ["truncated", "garbage"])
def test_compare_physics_on_a_corrupt_dataset(bad, name, capsys) -> None:
    assert main(["compare-physics", "--data", str(bad[name])]) == 2
    _one_clear_line(capsys, bad[name])


def test_plan_with_corrupt_training_data(bad, tmp_path, capsys) -> None:
    out = tmp_path / "plan"
    rc = main(["plan", "--task", "push_to_edge", "--model", "physics", "--sampler", "uniform", "--problems", "1",
               "--seed", "0", "--train-data", str(bad["truncated"]), "--out", str(out)])
    assert rc == 2
    _one_clear_line(capsys, bad["truncated"])
    assert not out.exists()


@pytest.mark.parametrize("name", ["junk", "hollow", "foreign", "good"])
def test_plan_with_a_junk_checkpoint(bad, name, tmp_path, capsys) -> None:
    out = tmp_path / "plan"
    rc = main(["plan", "--task", "push_to_edge", "--model", str(bad[name]), "--sampler", "uniform",
               "--problems", "1", "--seed", "0", "--out", str(out)])
    assert rc == 2
    assert "not an activepusher model checkpoint" in _one_clear_line(capsys, bad[name])
    assert not out.exists()


def test_a_good_dataset_still_reads(bad) -> None:
    assert len(ds.read(bad["good"])) == 40 and ds.read_metadata(bad["good"])["object"] == "cracker_box"
