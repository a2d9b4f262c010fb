"""Push models: structure, deterministic fast training, checkpoints, bad input."""

import numpy as np
import pytest
import torch

from components.config import ConfigError
from components.learning import models as mdl
from components.physics import push_physics


def test_physics_model_is_the_analytical_model_and_has_no_parameters(synthetic):
    u, _ = synthetic(20)
    m = mdl.build_model("physics", synthetic.size_xy)
    assert list(m.parameters()) == []
    torch.testing.assert_close(mdl.predict(m, u), push_physics(torch.as_tensor(u).float(), synthetic.size_xy))


def test_residual_adds_its_network_to_physics(synthetic):
    u, _ = synthetic(30)
    m = mdl.build_model("residual", synthetic.size_xy, mdl.ModelConfig(dtype="float64"))
    with torch.no_grad():
        m.net[-1].weight.zero_()
        m.net[-1].bias.copy_(torch.tensor([0.01, -0.02, 0.03]))
    expected = push_physics(torch.as_tensor(u), synthetic.size_xy) + torch.tensor([0.01, -0.02, 0.03], dtype=torch.float64)
    torch.testing.assert_close(mdl.predict(m, u), expected)


def test_a_push_from_the_plus_x_face_is_learned_to_move_toward_minus_x(synthetic):
    u, y = synthetic(60)
    m = mdl.build_model("mlp", synthetic.size_xy)
    mdl.fit(m, u, y, mdl.TrainingConfig(epochs=150), seed=0)
    probe = np.array([[0, 0.0, 0.2], [2, 0.0, 0.2]])
    pred = mdl.predict(m, probe)
    assert pred[0, 0] < -0.05 and pred[1, 0] > 0.05


def test_fit_lowers_the_error_and_is_deterministic(synthetic):
    u, y = synthetic(40)
    cfg = mdl.TrainingConfig(epochs=60)
    a, b, c = (mdl.build_model("mlp", synthetic.size_xy, seed=s) for s in (0, 0, 1))
    before = mdl.errors(mdl.predict(a, u), y)["se2"]
    ha = mdl.fit(a, u, y, cfg, seed=3)
    mdl.fit(b, u, y, cfg, seed=3)
    mdl.fit(c, u, y, cfg, seed=3)
    assert ha["loss"][-1] < 0.5 * ha["loss"][0]
    assert mdl.errors(mdl.predict(a, u), y)["se2"] < 0.5 * before
    for pa, pb in zip(a.parameters(), b.parameters()):
        assert torch.equal(pa, pb)
    assert not all(torch.equal(pa, pc) for pa, pc in zip(a.parameters(), c.parameters()))


@pytest.mark.parametrize("kind", ["mlp", "residual"])
def test_both_input_encodings_train_and_round_trip(kind, tmp_path, synthetic):
    u, y = synthetic(40)
    widths = {}
    for enc in ("raw", "onehot"):
        m = mdl.build_model(kind, synthetic.size_xy, mdl.ModelConfig(encoding=enc), seed=0)
        widths[enc] = m.net[0].in_features
        before = mdl.errors(mdl.predict(m, u), y)["se2"]
        h = mdl.fit(m, u, y, mdl.TrainingConfig(epochs=60), seed=3)
        assert h["loss"][-1] < 0.5 * h["loss"][0] and mdl.errors(mdl.predict(m, u), y)["se2"] < before
        path = mdl.save_checkpoint(tmp_path / f"{kind}-{enc}.pt", m, {"object": "x"})
        back, meta = mdl.load_checkpoint(path)
        assert back.config.encoding == enc and torch.allclose(mdl.predict(back, u), mdl.predict(m, u))
    extra = 3 if kind == "residual" else 0  # the physics prediction
    assert widths == {"raw": 3 + extra, "onehot": 6 + extra}


def test_a_checkpoint_without_an_encoding_is_the_one_hot_one(tmp_path, synthetic):
    m = mdl.build_model("mlp", synthetic.size_xy, mdl.ModelConfig(encoding="onehot"), seed=0)
    payload = mdl.checkpoint_payload(m, {"object": "x"})
    del payload["meta"]["model_config"]["encoding"]  # as written before the encoding was configurable
    back, _ = mdl.model_from_payload(payload)
    assert back.config.encoding == "onehot"


def test_fused_engine_is_the_autograd_algorithm(synthetic):
    u, y = synthetic(30)
    cfg = mdl.TrainingConfig(epochs=5, batch_size=7)
    losses = []
    for engine in ("fused", "autograd"):
        m = mdl.build_model("residual", synthetic.size_xy, mdl.ModelConfig(dtype="float64"), seed=2)
        losses.append(mdl.fit(m, u, y, cfg, seed=1, engine=engine)["loss"])
    np.testing.assert_allclose(losses[0], losses[1], rtol=1e-9)


def test_plateau_schedule_halves_the_rate_when_the_loss_stalls(synthetic):
    u, y = synthetic(20)
    m = mdl.build_model("mlp", synthetic.size_xy)
    h = mdl.fit(m, u, y, mdl.TrainingConfig(epochs=100, lr=1e-7, plateau_patience=5), seed=0)
    # halved while the change exceeds torch's eps (1e-8): 1e-7 → 5e-8 → 2.5e-8 → 1.25e-8
    assert h["lr"] == pytest.approx(1e-7 * 0.5**3)


@pytest.mark.parametrize("bad", ["nan_effect", "wrong_width", "bad_side", "row_mismatch"])
def test_bad_training_data_fails_before_training(bad, synthetic):
    u, y = synthetic(10)
    if bad == "nan_effect":
        y[3, 1] = np.nan
    elif bad == "wrong_width":
        u = np.c_[u, np.zeros(len(u))]
    elif bad == "bad_side":
        u[0, 0] = 1.5
    else:
        y = y[:-1]
    m = mdl.build_model("mlp", synthetic.size_xy)
    before = [p.clone() for p in m.parameters()]
    with pytest.raises(ValueError, match="NaN|shape|side|rows"):
        mdl.fit(m, u, y)
    assert all(torch.equal(a, b) for a, b in zip(before, m.parameters()))


def test_unknown_kind_and_bad_extents_are_config_errors(synthetic):
    with pytest.raises(ConfigError, match="known kinds: mlp, residual, physics"):
        mdl.build_model("gp", synthetic.size_xy)
    with pytest.raises(ConfigError, match="size_xy"):
        mdl.build_model("mlp", (0.1, -0.2))


def test_checkpoint_round_trip_with_weights_only(tmp_path, synthetic):
    u, y = synthetic(20)
    m = mdl.build_model("residual", synthetic.size_xy)
    mdl.fit(m, u, y, mdl.TrainingConfig(epochs=10))
    path = mdl.save_checkpoint(tmp_path / "m.pt", m, {"object": "mug", "n_labelled": 20})
    m2, meta = mdl.load_checkpoint(path)
    assert meta["object"] == "mug" and meta["kind"] == "residual" and meta["size_xy"] == list(synthetic.size_xy)
    assert meta["model_config"]["hidden"] == [32, 64, 64, 32, 32]
    torch.testing.assert_close(mdl.predict(m2, u), mdl.predict(m, u))
    with pytest.raises(ValueError, match="object"):
        mdl.save_checkpoint(tmp_path / "x.pt", m, {})


def test_predict_in_batches_equals_one_batch(synthetic):
    u, _ = synthetic(50)
    m = mdl.build_model("residual", synthetic.size_xy)
    torch.testing.assert_close(mdl.predict(m, u, batch=7), mdl.predict(m, u))


@pytest.mark.parametrize(("dtype", "n"), [("float32", 30), ("float64", 30), ("float32", 25), ("float32", 22)])
def test_seeds_fitted_together_end_as_each_fitted_alone(synthetic, dtype, n):
    """`fit_seeds`: one batched network over the seeds, each seed with its own data, init and
    minibatch order, ends with exactly the weights and losses of its own `fit` (the same
    operations on the same layout, so the same rounding); a partial last minibatch (of 2, 4 and
    1: MKL's batched GEMMs round the last two otherwise on our development machine, where they
    run per seed), and a learning rate high enough and a patience short enough that the seeds'
    plateau schedules part, so Adam also runs per group of seeds."""
    cfg = mdl.TrainingConfig(epochs=12, batch_size=7, plateau_patience=0, lr=0.05)
    data = [synthetic(n, seed=i) for i in range(3)]
    seeds = [5, 1, 9]

    def fresh(s):
        return mdl.build_model("residual", synthetic.size_xy, mdl.ModelConfig(dtype=dtype), seed=s)

    alone = [fresh(s) for s in seeds]
    hist_alone = [mdl.fit(m, u, y, cfg, seed=s) for m, (u, y), s in zip(alone, data, seeds)]
    together = [fresh(s) for s in seeds]
    hist = mdl.fit_seeds(together, data, seeds, cfg)
    if n == 30:
        assert len({h["lr"] for h in hist_alone}) > 1  # the schedules parted
    for a, t, ha, ht in zip(alone, together, hist_alone, hist):
        assert ht["loss"] == ha["loss"] and ht["lr"] == ha["lr"]
        for pa, pt in zip(a.parameters(), t.parameters()):
            assert torch.equal(pt, pa)


def test_fit_seeds_refuses_what_it_cannot_batch(synthetic):
    u, y = synthetic(20)
    m = [mdl.build_model("residual", synthetic.size_xy, seed=s) for s in range(2)]
    with pytest.raises(ValueError, match="one size"):
        mdl.fit_seeds(m, [(u, y), (u[:10], y[:10])], [0, 1])
    with pytest.raises(ValueError, match="one data set and one seed per model"):
        mdl.fit_seeds(m, [(u, y)], [0, 1])
    other = mdl.build_model("residual", synthetic.size_xy, mdl.ModelConfig(hidden=[8]), seed=0)
    with pytest.raises(ValueError, match="one architecture"):
        mdl.fit_seeds([m[0], other], [(u, y), (u, y)], [0, 1])
