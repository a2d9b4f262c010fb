"""NTK posterior variance: equal to the textbook computation, small at data, large away from it."""

import numpy as np
import pytest
import torch
from torch import nn

from components import push
from components.learning import models as mdl
from components.learning.uncertainty import NoParametersError, UncertaintyModel, posterior_variance
from components.push import InvalidPushError

SIGMA = 0.005


@pytest.fixture(scope="session")
def brute_force(per_sample_gradients):
    def brute_force(model: nn.Module, x_train, x_query, sigma=SIGMA) -> torch.Tensor:
        """Textbook GP: scale K so the mean training diagonal is 1; diag(Kqq − Kqt (Ktt + σ²I)⁻¹ Ktq)."""
        gt, gq = per_sample_gradients(model, x_train), per_sample_gradients(model, x_query)
        s = 1.0 / (gt * gt).sum(1).mean()
        k_tt, k_qt, k_qq = s * gt @ gt.T, s * gq @ gt.T, s * (gq * gq).sum(1)
        a = k_tt + sigma**2 * torch.eye(len(gt), dtype=gt.dtype)
        return k_qq - (k_qt * torch.linalg.solve(a, k_qt.T).T).sum(1)

    return brute_force


def small_tanh_net() -> nn.Module:
    torch.manual_seed(0)
    return nn.Sequential(nn.Linear(2, 8), nn.Tanh(), nn.Linear(8, 8), nn.Tanh(), nn.Linear(8, 2)).double()


def test_generic_module_matches_brute_force_in_float64(brute_force):
    net = small_tanh_net()  # Tanh: not an MLP the layer path knows, so the Jacobian path runs
    rng = np.random.default_rng(0)
    xt, xq = torch.tensor(rng.normal(size=(12, 2))), torch.tensor(rng.normal(size=(25, 2)) * 2)
    torch.testing.assert_close(posterior_variance(net, xt, xq, SIGMA), brute_force(net, xt, xq), rtol=1e-7, atol=1e-12)


@pytest.mark.parametrize("encoding", ["raw", "onehot"])
@pytest.mark.parametrize("kind", ["mlp", "residual"])
def test_layer_factorized_push_models_match_brute_force_in_float64(kind, encoding, brute_force):
    model = mdl.build_model(kind, (0.1, 0.2), mdl.ModelConfig(dtype="float64", encoding=encoding), seed=1)
    ut, uq = push.sample(30, 1), push.sample(40, 2)
    fast = posterior_variance(model, ut, uq, SIGMA, method="layers")
    torch.testing.assert_close(fast, brute_force(model, torch.as_tensor(ut), torch.as_tensor(uq)), rtol=1e-7, atol=1e-12)
    torch.testing.assert_close(fast, posterior_variance(model, ut, uq, SIGMA, method="jacobian"), rtol=1e-7, atol=1e-12)


def twins(kind="residual"):
    m32 = mdl.build_model(kind, (0.1, 0.2), seed=0)
    m64 = mdl.build_model(kind, (0.1, 0.2), mdl.ModelConfig(dtype="float64"), seed=0)
    m64.load_state_dict({k: v.double() for k, v in m32.state_dict().items()})
    return m32, m64


def test_float32_model_is_close_to_its_float64_twin():
    m32, m64 = twins()
    ut, uq = push.sample(100, 1), push.sample(500, 2)
    v32, v64 = posterior_variance(m32, ut, uq), posterior_variance(m64, ut, uq)
    assert v32.dtype == torch.float32
    assert float((v32.double() - v64).abs().max()) < 0.05 * float(v64.median())
    # the kernel is accumulated in float64: elementwise, not just on the scale of the median
    um64 = UncertaintyModel(m64, ut)
    plain = um64.variance_from_factors(um64.factors(uq), exact=True)
    assert float(((v32.double() - plain) / plain).abs().max()) < 1e-5


@pytest.mark.parametrize("kind", ["mlp", "residual"])
def test_packed_fast_path_is_the_plain_formula(kind):
    _, m64 = twins(kind)
    ut, uq = push.sample(37, 3), push.sample(301, 4)
    um = UncertaintyModel(m64, ut)
    plain = um.variance_from_factors(um.factors(uq), exact=True)
    for chunk in (64, 4096):  # several chunks, a partial last one, and one chunk for all
        torch.testing.assert_close(um.variance(uq, chunk=chunk), plain, rtol=1e-9, atol=1e-15)
    assert float(um.variance(uq).min()) >= 0.0


def test_float32_precision_is_measured_against_float64_and_ranks_the_same():
    """precision='float32' (the planner's candidate ranking): a few percent off where the variance
    is small, and the lowest of b = 5 candidates is nearly always the same one."""
    m32, _ = twins()
    ut, uq = push.sample(50, 1), push.sample(5000, 2)
    v64 = UncertaintyModel(m32, ut).variance(uq).double()
    v32 = UncertaintyModel(m32, ut, precision="float32").variance(uq).double()
    rel = ((v32 - v64) / v64).abs()
    assert float(rel.median()) < 1e-2 and float(rel.max()) < 0.2  # measured: 1.6e-3, 6e-2
    same = (v32.view(-1, 5).argmin(1) == v64.view(-1, 5).argmin(1)).double().mean()  # measured: 0.996
    assert float(same) > 0.97
    with pytest.raises(ValueError, match="precision"):
        UncertaintyModel(m32, ut, precision="float16")


def test_variance_is_smallest_at_training_points_and_grows_away():
    torch.manual_seed(3)
    net = nn.Sequential(nn.Linear(1, 16), nn.LeakyReLU(0.1), nn.Linear(16, 16), nn.LeakyReLU(0.1), nn.Linear(16, 1)).double()
    xt = torch.linspace(-0.5, 0.5, 8, dtype=torch.float64)[:, None]
    at_train = posterior_variance(net, xt, xt)
    away = posterior_variance(net, xt, torch.tensor([[1.0], [2.0], [4.0], [8.0]], dtype=torch.float64))
    assert float(at_train.max()) < SIGMA**2  # conditioned on noisy observations there
    assert float(away[0]) > 10 * float(at_train.max())
    assert torch.all(away[1:] > away[:-1])


def test_push_model_variance_at_training_pushes_is_below_the_pool():
    model = mdl.build_model("residual", (0.1, 0.2), seed=0)
    ut, up = push.sample(40, 1), push.sample(400, 2)
    um = UncertaintyModel(model, ut)
    assert float(um.variance(ut).max()) < float(um.variance(up).median())


def test_reusable_model_equals_the_function_and_chunking_does_not_matter():
    model = mdl.build_model("mlp", (0.1, 0.2), mdl.ModelConfig(dtype="float64"), seed=0)
    ut, uq = push.sample(20, 1), push.sample(100, 2)
    um = UncertaintyModel(model, ut)
    torch.testing.assert_close(um.variance(uq, chunk=7), posterior_variance(model, ut, uq))


def test_physics_model_has_no_uncertainty_to_offer():
    with pytest.raises(NoParametersError, match="no trainable parameters"):
        posterior_variance(mdl.build_model("physics", (0.1, 0.2)), push.sample(5, 0), push.sample(5, 1))


def test_bad_inputs_are_named():
    model = mdl.build_model("mlp", (0.1, 0.2))
    good = push.sample(5, 0)
    bad = good.copy()
    bad[2, 2] = np.inf
    with pytest.raises(InvalidPushError, match="x_query.*push 2.*NaN or infinity"):
        posterior_variance(model, good, bad)
    with pytest.raises(InvalidPushError, match="x_train.*shape"):
        posterior_variance(model, np.zeros((3, 4)), good)
    with pytest.raises(ValueError, match="x_train is empty"):
        posterior_variance(model, np.zeros((0, 3)), good)
    with pytest.raises(ValueError, match="sigma"):
        posterior_variance(model, good, good, sigma=0.0)
    with pytest.raises(ValueError, match="width 3.*width 2"):
        posterior_variance(small_tanh_net(), torch.zeros(4, 3, dtype=torch.float64), torch.zeros(2, 2, dtype=torch.float64))
