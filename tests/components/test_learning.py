"""One active-learning run: the protocol's bookkeeping, determinism and resumption, labellers,
bad input; and the `activepusher learn` command end to end on a small dataset file."""

import json

import numpy as np
import pandas as pd
import pytest
import torch

from components import dataset as ds
from components.config import ConfigError
from components.learning import models as mdl
from components.learning import rounds as learning
from orchestration.cli.main import main

CFG = learning.LearningConfig(initial_size=8, rounds=2, batch_size=4, training=mdl.TrainingConfig(epochs=25))


@pytest.fixture(scope="module")
def data(synthetic):
    u, y = synthetic(110, seed=5)
    return u[:80], y[:80], u[80:], y[80:]


@pytest.fixture(scope="module")
def run(synthetic):
    """`run(data, **changes)`: one learning run on the data with the module's defaults."""

    def run(data, labeller=None, seed=0, on_round=None, resume=None, **spec):
        pool_u, pool_y, test_u, test_y = data
        spec = learning.RunSpec(**{"object_name": "mug", "size_xy": synthetic.size_xy, "kind": "residual",
                                   "strategy": "bait", "config": CFG, **spec})
        return learning.run(learning.LearningData(pool_u, test_u, test_y), pool_y if labeller is None else labeller,
                            spec, seed=seed, on_round=on_round, resume=resume)

    return run


@pytest.fixture(scope="module")
def records(data, run):
    return run(data)


def test_rounds_grow_the_labelled_set_with_distinct_pool_pushes(data, records):
    pool_u = data[0]
    assert [r.round for r in records] == [0, 1, 2]
    assert [r.n_labelled for r in records] == [8, 12, 16]
    everything = sum((r.chosen for r in records), [])
    assert len(set(everything)) == 16 and records[-1].labelled == everything
    # the initial batch is spread evenly over the four faces
    assert np.bincount(pool_u[records[0].chosen, 0].astype(int), minlength=4).tolist() == [2, 2, 2, 2]
    np.testing.assert_allclose(records[1].chosen_effects, data[1][records[1].chosen])
    for r in records:
        assert r.test_se2 == pytest.approx(r.test_position + 0.2 * r.test_rotation, rel=1e-9)


def test_checkpoint_of_a_round_reproduces_its_test_error(data, records):
    model, meta = mdl.model_from_payload(mdl.payload_from_bytes(records[2].checkpoint))
    assert meta["object"] == "mug" and meta["kind"] == "residual" and meta["n_labelled"] == 16
    # the checkpoint carries exactly the pushes it was trained on (for active planning)
    np.testing.assert_array_equal(np.asarray(meta["train_pushes"]), data[0][records[2].labelled])
    assert mdl.errors(mdl.predict(model, data[2]), data[3])["se2"] == pytest.approx(records[2].test_se2)


def test_same_seed_same_run_and_resume_continues_identically(data, records, run):
    calls = []
    again = run(data, on_round=calls.append)
    assert [r.chosen for r in again] == [r.chosen for r in records]
    assert [r.test_se2 for r in again] == [r.test_se2 for r in records]
    assert [c.round for c in calls] == [0, 1, 2]
    # a learner that died after round 0 (checkpoint lost) is restarted from what it reported
    head = [records[0].with_checkpoint(None)]
    resumed = run(data, resume=head)
    assert [r.chosen for r in resumed] == [r.chosen for r in records]
    assert resumed[2].test_se2 == records[2].test_se2
    other = run(data, seed=1)
    assert other[1].chosen != records[1].chosen


def test_a_run_resumed_from_its_last_checkpoint_continues_bit_for_bit(data, records, run):
    """What the sweep's learner hands back: every round so far, only the last with its
    checkpoint's bytes (the model that chooses the next batch, not refitted)."""
    head = [records[0].with_checkpoint(None), records[1]]
    resumed = run(data, resume=head)
    assert resumed[:2] == head and resumed[2].round == 2
    _same_run(resumed[2:], records[2:])
    # a checkpoint that is not the model of that round would choose another batch
    wrong = [records[0].with_checkpoint(None), records[1].with_checkpoint(records[0].checkpoint)]
    assert run(data, resume=wrong)[2].chosen != records[2].chosen


def test_a_callable_labeller_is_asked_for_exactly_the_chosen_pushes(data, synthetic, run):
    pool_u = data[0]
    asked = []

    def live(u: np.ndarray) -> np.ndarray:
        asked.append(u.copy())
        out = mdl.predict(mdl.build_model("physics", synthetic.size_xy, mdl.ModelConfig(dtype="float64")), u).numpy()
        out[0] = np.nan  # the first push of every batch "fell off the table"
        return out

    recs = run(data, labeller=live, strategy="random")
    assert len(asked) == 3
    for u, r in zip(asked, recs):
        np.testing.assert_array_equal(u, pool_u[r.chosen])
    assert [r.n_failed for r in recs] == [1, 2, 3]
    assert [r.n_labelled for r in recs] == [7, 10, 13]


def _same_run(a: list, b: list) -> None:
    """Two runs' records are the same run: choices, labels, errors, losses and final weights bit
    for bit (the seconds, and how many seeds were fitted together, aside)."""
    timing = {"fit_seconds", "select_seconds", "fitted_together"}
    def plain(records: list) -> str:  # as JSON, where a failed push's NaN equals itself
        return json.dumps([{k: v for k, v in r.items() if k not in timing} for r in records])

    assert plain(a) == plain(b)
    for ra, rb in zip(a, b):
        sa, sb = (mdl.payload_from_bytes(r.checkpoint)["state_dict"] for r in (ra, rb))
        assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


def _spec(synthetic) -> learning.RunSpec:
    return learning.RunSpec(object_name="mug", size_xy=synthetic.size_xy, kind="residual", strategy="bait", config=CFG)


def test_seeds_in_lockstep_are_each_seeds_own_run(data, synthetic, run):
    """`run_seeds` fits the seeds as one batched network each round, and every seed's records
    are its own `run`'s, bit for bit: here with one seed resumed from a later round than the
    others, and one whose failed labels leave it a training set of another size (fitted alone)."""
    pool_u, pool_y, test_u, test_y = data
    bad = pool_u[learning.initial_batch(pool_u, CFG.initial_size, 2)[0]]  # seed 2's first push fails

    def labels(u: np.ndarray) -> np.ndarray:
        idx = [int(np.flatnonzero((pool_u == row).all(1))[0]) for row in u]
        return np.where((u == bad).all(1, keepdims=True), np.nan, pool_y[idx])

    seeds = [0, 1, 2, 3]
    alone = [run(data, seed=s, labeller=labels) for s in seeds]
    assert [r.n_labelled for r in alone[2]] == [7, 11, 15]  # the odd size out
    resumes = [[], [r.with_checkpoint(None) for r in alone[1][:2]], [], []]
    rounds_seen: list[tuple[int, int]] = []
    together = learning.run_seeds(learning.LearningData(pool_u, test_u, test_y), labels, _spec(synthetic), seeds=seeds,
                                  resumes=resumes, on_round=lambda i, rec: rounds_seen.append((i, rec.round)))
    for s, mine, theirs in zip(seeds, together, alone):
        _same_run(mine[len(resumes[s]):], theirs[len(resumes[s]):])
    assert sorted(rounds_seen) == [(0, 0), (0, 1), (0, 2), (1, 2), (2, 0), (2, 1), (2, 2), (3, 0), (3, 1), (3, 2)]
    # seeds 0 and 3 fitted together every round; seed 1 did its round 2 as they did round 0, on
    # another training-set size, and seed 2's failed push kept it a size of its own: both alone
    assert [r.fitted_together for r in together[0]] == [2, 2, 2]
    assert together[1][2].fitted_together == 1
    assert [r.fitted_together for r in together[2]] == [1, 1, 1]
    assert [r.fitted_together for r in alone[0]] == [1, 1, 1]


def test_seeds_in_lockstep_stop_at_their_own_last_round(data, synthetic, records):
    pool_u, pool_y, test_u, test_y = data
    arrays = learning.LearningData(pool_u, test_u, test_y)
    got = learning.run_seeds(arrays, pool_y, _spec(synthetic), seeds=[0, 0], last_rounds=[0, 1])
    assert [len(g) for g in got] == [1, 2]
    _same_run(got[1], records[:2])
    with pytest.raises(ConfigError, match="one resume and one last round per seed"):
        learning.run_seeds(arrays, pool_y, _spec(synthetic), seeds=[0, 1], last_rounds=[1])


def test_physics_model_runs_with_random_and_refuses_kernels(data, run):
    recs = run(data, kind="physics", strategy="random")
    assert len({r.test_se2 for r in recs}) == 1  # nothing to learn
    with pytest.raises(ConfigError, match="physics model has no parameters"):
        run(data, kind="physics", strategy="bait")


def test_bad_input_fails_before_any_labelling(data, synthetic, run):
    pool_u, pool_y, test_u, test_y = data
    asked = []
    labeller = lambda u: asked.append(u) or np.zeros((len(u), 3))  # noqa: E731
    with pytest.raises(ConfigError, match="known strategies"):
        run(data, strategy="uncertainty", labeller=labeller)
    with pytest.raises(ConfigError, match="pool holds only 80"):
        run(data, config=CFG.model_copy(update={"rounds": 30}), labeller=labeller)
    bad = test_y.copy()
    bad[4, 0] = np.inf
    with pytest.raises(ValueError, match="test effects.*row 4"):
        learning.run(learning.LearningData(pool_u, test_u, bad), labeller,
                     learning.RunSpec(object_name="mug", size_xy=synthetic.size_xy, kind="mlp", strategy="random", config=CFG))
    bad_y = pool_y.copy()
    bad_y[10, 2] = np.nan
    with pytest.raises(ValueError, match="pool effects.*row 10"):
        run(data, labeller=bad_y)
    assert asked == []


def _write_dataset(path, u, y, metadata=None) -> None:
    n = len(u)
    df = pd.DataFrame({"push_id": np.arange(n), "side": u[:, 0].astype(np.int8), "offset": u[:, 1],
                       "distance": u[:, 2], "start_x": 0.0, "start_y": 0.0, "start_theta": 0.0,
                       "dx": y[:, 0], "dy": y[:, 1], "dtheta": y[:, 2], "status": "ok"})
    ds.write(df, path, {"object": "mug"} if metadata is None else metadata)
    ds.read(path)


def test_learn_command_prints_rounds_writes_results_and_resumes(tmp_path, capsys, synthetic):
    u, y = synthetic(70, seed=2)
    data = tmp_path / "mug_seed0.parquet"
    _write_dataset(data, u, y)
    out = tmp_path / "run"
    args = ["learn", "--data", str(data), "--model", "mlp", "--strategy", "bait", "--seed", "0", "--rounds", "1",
            "--batch", "4", "--initial", "8", "--pool", "50", "--test", "20", "--epochs", "20", "--out", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "mug: mlp/bait" in text and "results in" in text
    def rounds() -> list[dict]:  # the sweep's layout: rounds/roundNNN.json, checkpoints/nN.pt
        return [json.loads(f.read_text()) for f in sorted((out / "rounds").glob("round*.json"))]

    assert [r["n_labelled"] for r in rounds()] == [8, 12]
    assert json.loads((out / "result.json").read_text())["step"] == 12
    model, meta = mdl.load_checkpoint(out / "checkpoints" / "n12.pt")
    assert meta["object"] == "mug" and meta["n_labelled"] == 12
    # one more round: the first two are taken from disk, not recomputed
    assert main([a if a != "1" else "2" for a in args]) == 0
    text = capsys.readouterr().out
    assert text.count("(resumed)") >= 2
    assert [r["n_labelled"] for r in rounds()] == [8, 12, 16]
    # another run into the same folder is refused, naming it
    assert main([a if a != "bait" else "random" for a in args]) == 2
    assert "holds results of a different run" in capsys.readouterr().err


def test_learn_command_rejects_bad_input_cleanly(tmp_path, capsys, synthetic):
    u, y = synthetic(30, seed=2)
    data = tmp_path / "mug_seed0.parquet"
    _write_dataset(data, u, y)
    out = tmp_path / "out"
    base = ["learn", "--data", str(data), "--model", "mlp", "--seed", "0", "--out", str(out), "--pool", "20", "--test", "5"]
    assert main(base + ["--strategy", "nope"]) == 2
    assert "known strategies" in capsys.readouterr().err
    assert main(base + ["--strategy", "bait"]) == 2  # 10 + 9 × 10 pushes do not fit a pool of 20
    assert "pool holds only 20" in capsys.readouterr().err
    assert main(base + ["--strategy", "random", "--set", "training.epochs=-3"]) == 2
    assert "training.epochs" in capsys.readouterr().err
    assert main(base[:-2] + ["--test", "500", "--strategy", "random", "--rounds", "1"]) == 2
    assert "only 30 pushes are ok" in capsys.readouterr().err
    assert not out.exists()  # nothing was written


def test_learn_command_takes_the_object_from_the_dataset_and_checks_it(tmp_path, capsys, synthetic):
    u, y = synthetic(30, seed=2)
    data = tmp_path / "anything.parquet"
    _write_dataset(data, u, y)
    base = ["learn", "--data", str(data), "--model", "mlp", "--strategy", "random", "--rounds", "0", "--initial", "8",
            "--pool", "20", "--test", "5", "--epochs", "5", "--out", str(tmp_path / "out")]
    assert main(base + ["--object", "banana"]) == 2
    assert "collected with 'mug'" in capsys.readouterr().err
    assert main(base) == 0 and "mug: mlp/random" in capsys.readouterr().out
    bare = tmp_path / "bare.parquet"
    _write_dataset(bare, u, y, metadata={})
    assert main(["learn", "--data", str(bare), "--model", "mlp", "--strategy", "random"]) == 2
    assert "records no object" in capsys.readouterr().err
