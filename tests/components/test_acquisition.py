"""Acquisition strategies: BAIT really lowers the total posterior variance; every strategy gives
distinct, reproducible indices; each is a `Strategy` class with its own options, built alike from
its name or from a sweep's settings; bad input fails before any kernel is computed."""

import numpy as np
import pytest
import torch

from components import push
from components.config import ConfigError
from components.learning import acquisition as acq
from components.learning import models as mdl
from components.learning.uncertainty import NoParametersError
from components.push import InvalidPushError

SIGMA = 0.005


@pytest.fixture(scope="module")
def setup():
    model = mdl.build_model("residual", (0.1, 0.2), mdl.ModelConfig(dtype="float64"), seed=0)
    return model, push.sample(15, 1), push.sample(120, 2)


@pytest.fixture(scope="module")
def grads(setup, per_sample_gradients):
    """Explicit per-sample gradients of the training set and the pool, computed once."""
    model, ut, up = setup
    return per_sample_gradients(model, torch.as_tensor(ut)), per_sample_gradients(model, torch.as_tensor(up))


def total_posterior_variance(gt, gp, sel) -> float:
    """Brute force: textbook GP on explicit gradients conditioned on train ∪ batch (noise σ), kernel
    scaled by the training set's mean diagonal as the strategy sees it, summed over train ∪ pool."""
    gx = torch.cat([gt, gp])
    k = gx @ gx.T / (gt * gt).sum(1).mean()
    cond = list(range(len(gt))) + [len(gt) + int(i) for i in sel]
    k_xc, k_cc = k[:, cond], k[cond][:, cond]
    a = k_cc + SIGMA**2 * torch.eye(len(cond), dtype=k.dtype)
    return float(torch.diagonal(k).sum() - torch.trace(k_xc @ torch.linalg.solve(a, k_xc.T)))


def test_bait_lowers_total_posterior_variance_more_than_random(setup, grads):
    model, ut, up = setup
    bait = total_posterior_variance(*grads, acq.select("bait", model, ut, up, 8))
    randoms = [total_posterior_variance(*grads, acq.select("random", model, ut, up, 8, seed=s)) for s in range(10)]
    before = total_posterior_variance(*grads, [])
    assert bait < min(randoms) < before


def test_bait_forward_is_the_exact_greedy_on_the_objective(setup, grads):
    model, ut, up = setup
    gt, gp = grads[0], grads[1][:40]
    chosen: list[int] = []
    for _ in range(4):
        rest = [c for c in range(40) if c not in chosen]
        chosen.append(min(rest, key=lambda c: total_posterior_variance(gt, gp, chosen + [c])))
    fast = acq.select("bait", model, ut, up[:40], 4, mode="forward")
    assert fast.tolist() == chosen


def test_bait_forward_backward_is_the_exact_greedy_then_the_exact_removal(setup, grads):
    model, ut, up = setup
    gt, gp = grads[0], grads[1][:40]
    gx = torch.cat([gt, gp])
    k = gx @ gx.T / (gt * gt).sum(1).mean()  # the kernel once; the objective as in total_posterior_variance

    def objective(sel: list[int]) -> float:
        cond = list(range(len(gt))) + [len(gt) + c for c in sel]
        a = k[cond][:, cond] + SIGMA**2 * torch.eye(len(cond), dtype=k.dtype)
        return float(torch.diagonal(k).sum() - torch.trace(k[:, cond] @ torch.linalg.solve(a, k[:, cond].T)))

    chosen: list[int] = []
    for _ in range(6):  # forward to 2B
        chosen.append(min((c for c in range(40) if c not in chosen), key=lambda c: objective(chosen + [c])))
    while len(chosen) > 3:  # backward: drop the point whose removal raises the objective least
        chosen.remove(min(chosen, key=lambda r: objective([c for c in chosen if c != r])))
    fast = acq.select("bait", model, ut, up[:40], 3)
    assert fast.tolist() == chosen


def test_bait_picks_of_a_float32_model_are_those_of_its_float64_twin():
    """BAIT's pool kernel tiles run in the model's dtype: float32 rounding must not change the picks."""
    m32 = mdl.build_model("residual", (0.1, 0.2), seed=4)
    m64 = mdl.build_model("residual", (0.1, 0.2), mdl.ModelConfig(dtype="float64"), seed=4)
    m64.load_state_dict({k: v.double() for k, v in m32.state_dict().items()})
    ut, up = push.sample(30, 5), push.sample(400, 6)
    for mode in ("forward_backward", "forward"):
        assert acq.select("bait", m32, ut, up, 6, mode=mode).tolist() == acq.select("bait", m64, ut, up, 6, mode=mode).tolist()


def test_bald_takes_the_largest_variances_and_batchbald_spreads_out(setup):
    from components.learning.uncertainty import posterior_variance
    model, ut, up = setup
    var = posterior_variance(model, ut, up).numpy()
    bald = acq.select("bald", model, ut, up, 5)
    assert set(bald) == set(np.argsort(-var)[:5])
    bb = acq.select("batchbald", model, ut, up, 5)
    assert bb[0] == np.argmax(var)
    # greedy log-det conditions on what it took: a duplicate of the first pick is worth nothing
    up2 = np.concatenate([up, up[[bb[0]]]])
    assert len(up2) - 1 not in acq.select("batchbald", model, ut, up2, 5)


@pytest.mark.parametrize("strategy", acq.STRATEGIES)
def test_unique_in_range_and_reproducible(setup, strategy):
    model, ut, up = setup
    a = acq.select(strategy, model, ut, up, 10, seed=4)
    b = acq.select(strategy, model, ut, up, 10, seed=4)
    assert a.dtype == np.int64 and len(a) == 10 and len(set(a.tolist())) == 10
    assert a.min() >= 0 and a.max() < len(up)
    assert np.array_equal(a, b)


def test_whole_pool_can_be_taken(setup):
    model, ut, up = setup
    for strategy in acq.STRATEGIES:
        assert sorted(acq.select(strategy, model, ut, up[:6], 6).tolist()) == list(range(6))


def test_random_and_badge_depend_on_the_seed(setup):
    model, ut, up = setup
    for strategy in ("random", "badge"):
        picks = {tuple(acq.select(strategy, model, ut, up, 5, seed=s)) for s in range(4)}
        assert len(picks) > 1


def test_coreset_picks_the_point_farthest_from_the_training_set(setup, grads):
    model, ut, up = setup
    first = int(acq.select("coreset", model, ut, up, 1)[0])
    g_t, g_p = grads
    d = torch.cdist(g_p, g_t).min(1).values
    assert first == int(torch.argmax(d))


def test_bad_input_fails_before_work(setup, monkeypatch):
    model, ut, up = setup
    calls = []
    monkeypatch.setattr(acq, "UncertaintyModel", lambda *a, **k: calls.append(1))
    with pytest.raises(acq.UnknownStrategyError, match="known strategies: random, bait, bald, batchbald, badge, lcmd, coreset"):
        acq.select("entropy", model, ut, up, 5)
    with pytest.raises(ConfigError, match="larger than the pool"):
        acq.select("bait", model, ut, up[:4], 5)
    bad = up.copy()
    bad[7, 1] = np.nan
    with pytest.raises(InvalidPushError, match="x_pool.*push 7"):
        acq.select("bait", model, ut, bad, 5)
    with pytest.raises(InvalidPushError, match="x_train.*shape"):
        acq.select("bald", model, np.zeros((3, 2)), up, 5)
    with pytest.raises(ConfigError, match="no option"):
        acq.select("bait", model, ut, up, 5, sketch=512)
    with pytest.raises(ConfigError, match="bait options: mode = 'backward'"):
        acq.select("bait", model, ut, up, 5, mode="backward")
    with pytest.raises(ConfigError, match="positive integer"):
        acq.select("bald", model, ut, up, 0)
    assert calls == []


def test_physics_model_only_allows_random():
    model = mdl.build_model("physics", (0.1, 0.2))
    up = push.sample(20, 0)
    assert len(acq.select("random", model, np.zeros((0, 3)), up, 3)) == 3
    with pytest.raises(NoParametersError):
        acq.select("bait", model, push.sample(3, 1), up, 3)


def test_packed_row_norms_are_the_plain_row_norms():
    """The fast kernel (`PackedPoolKernel.row_sq`) against the readable `posterior_row_sq`, in float64
    (so only rounding separates them) and in the float32 the selection runs in."""
    from components.learning.uncertainty import UncertaintyModel, check_inputs

    for dtype, rtol in (("float64", 1e-10), ("float32", 5e-2)):
        m = mdl.build_model("residual", (0.1, 0.2), mdl.ModelConfig(dtype=dtype), seed=3)
        ut, up = push.sample(25, 7), push.sample(700, 8)
        um = UncertaintyModel(m, ut, SIGMA)
        fp = um.factors(up, "x_pool")
        vp, vt = acq._whitened_pool(um, fp), um.whitened(um.train_factors)
        plain = acq.posterior_row_sq(um, fp, vp, vt, tile=128)
        fast = acq.PackedPoolKernel(um, check_inputs(m, up, "p"), check_inputs(m, ut, "t")).row_sq(vp, vt, tile=96)
        np.testing.assert_allclose(fast.numpy(), plain.numpy(), rtol=rtol)


def test_bait_picks_are_those_of_the_plain_path():
    """The fast row norms do not change BAIT's picks: the same batch as the plain `posterior_row_sq`
    path (select without the pushes), on a float32 model and a pool of several tiles."""
    m = mdl.build_model("residual", (0.1636, 0.2138), seed=0)
    ut, up = push.sample(40, 1), push.sample(1500, 2)
    for mode in ("forward_backward", "forward"):
        fast = acq.select("bait", m, ut, up, 8, mode=mode)
        um = acq.UncertaintyModel(m, ut, SIGMA)
        plain = acq._bait(um, um.factors(up, "x_pool"), 8, np.random.default_rng(0), mode=mode)
        assert fast.tolist() == plain.tolist()


def test_every_strategy_name_is_a_class_with_its_own_options(setup):
    model, ut, up = setup
    assert acq.STRATEGIES == ("random", "bait", "bald", "batchbald", "badge", "lcmd", "coreset")  # as users type them
    for name in acq.STRATEGIES:
        cls = acq.strategy_class(name)
        assert issubclass(cls, acq.Strategy) and cls.name == name
        built = acq.strategy(name)
        assert isinstance(built, cls) and isinstance(built.options, cls.Options)
        # the same picks whether the strategy is named or handed over whole
        assert built.select(model, ut, up, 4, seed=2).tolist() == acq.select(name, model, ut, up, 4, seed=2).tolist()
    assert [n for n in acq.STRATEGIES if acq.strategy_class(n).Options.model_fields] == ["bait"]
    assert not acq.strategy("random").needs_kernel and all(acq.strategy(n).needs_kernel for n in acq.STRATEGIES[1:])


def test_a_strategys_options_come_from_its_own_model_or_from_the_settings(setup):
    model, ut, up = setup
    with pytest.raises(ConfigError, match=r"strategy 'random' has no option\(s\) \['mode'\]; its options: none"):
        acq.strategy("random", {"mode": "forward"})
    with pytest.raises(ConfigError, match="bait options: oversample = 0.5"):
        acq.strategy("bait", {"oversample": 0.5})
    with pytest.raises(ConfigError, match="go into the strategy"):
        acq.select(acq.strategy("bait"), model, ut, up, 3, mode="forward")
    settings = acq.AcquisitionOptions(bait_mode="forward", bait_oversample=3.0)
    bait = settings.strategy("bait")
    assert bait.options == acq.BaitOptions(mode="forward", oversample=3.0)
    assert bait.select(model, ut, up[:40], 3).tolist() == acq.select("bait", model, ut, up[:40], 3, mode="forward").tolist()
    assert settings.strategy("bald").options == acq.NoOptions()  # the settings give BAIT's options to BAIT alone
    assert acq.AcquisitionOptions().strategy("bait").options == acq.BaitOptions()  # one set of defaults
