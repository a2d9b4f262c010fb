"""Epistemic uncertainty of a trained network: the GP posterior variance under its empirical NTK.

Semantics (the paper, and the authors' code):
  k(a, b) = ⟨∇θ Σ_j f_j(a), ∇θ Σ_j f_j(b)⟩ over ALL parameters θ,
  scaled by s = 1 / mean_t k(t, t) over the training set (so the mean training diagonal is 1),
  var(q) = s k(q, q) − s k(q, T) (s K_TT + σ² I)⁻¹ s k(T, q).

Two ways to get the kernel, same numbers:
  * 'layers' (fast, our MLPs): for a Linear layer z = W h + b the gradient of Σf w.r.t. (W, b)
    is δ ⊗ [h, 1] with δ = ∂Σf/∂z, so that layer's kernel is (δ_a·δ_b)(h_a·h_b + 1). One
    forward and one backward-like pass over a whole batch gives every δ and h; the kernel is
    a sum of small Gram products. No per-sample Jacobian is ever formed.
  * 'jacobian' (any nn.Module): per-sample gradients with torch.func (vmap of grad), or an
    autograd loop where vmap cannot trace the module; k = G_a G_bᵀ.
Push models (components.models.PushModel) are differentiated through their network only: the
encoding and the physics base have no parameters, so they do not change the gradient.

The kernel products are taken in the model's dtype; the GP algebra (Cholesky, solves) runs in
float64, because σ² = 2.5e-5 against a unit diagonal leaves float32 too few digits there.

The physics-only model has no parameters, hence no NTK: it is refused with NoParametersError
(a ConfigError, so the CLI prints it cleanly) rather than reported as "certain everywhere".
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
import torch
from torch import nn

from components.config import ConfigError
from components.models import PushModel, check_pushes, mlp_layers

SIGMA = 0.005  # the paper's σ_d
Factors = list[tuple[Any, torch.Tensor | None]]  # per layer (δ or a constant δ·δ, h) or (G, None)


class NoParametersError(ConfigError):
    """The model has no trainable parameters (the analytical model): it has no NTK."""


def _params(model: nn.Module) -> list[torch.Tensor]:
    return [p for p in model.parameters() if p.requires_grad]


def _check_model(model: nn.Module) -> None:
    if not _params(model):
        kind = getattr(model, "kind", type(model).__name__)
        raise NoParametersError(
            f"model {kind!r} has no trainable parameters, so its NTK is zero and its uncertainty is undefined; "
            "use a learned model (mlp, residual) or an acquisition/sampling strategy that needs no kernel (random)"
        )


def _model_dtype(model: nn.Module) -> torch.dtype:
    return _params(model)[0].dtype


def check_inputs(model: nn.Module, x: Any, name: str) -> torch.Tensor:
    """x as a tensor in the model's dtype; canonical pushes for push models, a finite (N, d)
    matrix of the right width otherwise. Raises before any work."""
    dtype = _model_dtype(model)
    if isinstance(model, PushModel):
        return torch.as_tensor(check_pushes(x, name), dtype=dtype)
    xt = x if isinstance(x, torch.Tensor) else torch.as_tensor(np.asarray(x, dtype=np.float64))
    if xt.ndim != 2:
        raise ValueError(f"{name} must be a matrix (N, d), got shape {tuple(xt.shape)}")
    width = _input_width(model)
    if width is not None and xt.shape[1] != width:
        raise ValueError(f"{name} has width {xt.shape[1]}, but the model takes inputs of width {width}")
    if not torch.isfinite(xt).all():
        row = int(torch.nonzero(~torch.isfinite(xt).all(1))[0])
        raise ValueError(f"{name}: row {row} contains NaN or infinity")
    return xt.to(dtype)


def _input_width(model: nn.Module) -> int | None:
    for m in model.modules():
        if isinstance(m, nn.Linear):
            return m.in_features
    return None


def _split(model: nn.Module) -> tuple[nn.Module, Any]:
    """(the parameterized network, a map from the model's inputs to that network's inputs)."""
    if isinstance(model, PushModel):
        return model.net, model.features
    return model, lambda x: x


@torch.no_grad()
def _layer_factors(layers: list[tuple[nn.Linear, float | None]], x: torch.Tensor) -> Factors:
    hs, derivs = [], []
    h = x
    for lin, slope in layers:
        hs.append(h)
        z = torch.addmm(lin.bias, h, lin.weight.t())
        if slope is not None:
            h = torch.nn.functional.leaky_relu(z, slope)
            derivs.append((z > 0).to(z.dtype).mul_(1.0 - slope).add_(slope))  # φ'(z)
        else:
            h = z
    # δ_L = ∂Σf/∂z_L = 1 (so δ_a·δ_b = k, a constant); δ_l = φ'(z_l) ⊙ (W_{l+1}ᵀ δ_{l+1})
    k_out = layers[-1][0].out_features
    out: Factors = [(float(k_out), hs[-1])]
    delta = layers[-1][0].weight.sum(0).expand(len(x), -1) * derivs[-1] if len(layers) > 1 else None
    for i in range(len(layers) - 2, -1, -1):
        assert delta is not None
        out.append((delta, hs[i]))
        if i > 0:
            delta = (delta @ layers[i][0].weight).mul_(derivs[i - 1])
    return out[::-1]


def _jacobian_factors(net: nn.Module, x: torch.Tensor, chunk: int = 2048) -> Factors:
    """Per-sample gradients of the summed output, materialized: the generic (and baseline) way."""
    names = [n for n, p in net.named_parameters() if p.requires_grad]
    params = {n: p.detach() for n, p in net.named_parameters() if p.requires_grad}
    buffers = {n: b.detach() for n, b in net.named_buffers()}

    def f(p: dict[str, torch.Tensor], xi: torch.Tensor) -> torch.Tensor:
        return torch.func.functional_call(net, (p, buffers), (xi[None],)).sum()

    gfn = torch.func.vmap(torch.func.grad(f), in_dims=(None, 0))
    parts = []
    for i in range(0, len(x), chunk):
        xc = x[i : i + chunk]
        try:
            g = gfn(params, xc)
            parts.append(torch.cat([g[n].reshape(len(xc), -1) for n in names], 1))
        except Exception:  # a module vmap cannot trace: one autograd call per sample
            rows = []
            for xi in xc:
                out = net(xi[None]).sum()
                grads = torch.autograd.grad(out, [dict(net.named_parameters())[n] for n in names], allow_unused=True)
                rows.append(torch.cat([
                    (gr if gr is not None else torch.zeros_like(params[n])).reshape(-1) for gr, n in zip(grads, names)
                ]))
            parts.append(torch.stack(rows).detach())
    return [(torch.cat(parts) if parts else torch.zeros(0, sum(p.numel() for p in params.values())), None)]


def network_inputs(model: nn.Module, x: torch.Tensor) -> torch.Tensor:
    """What the parameterized network sees for inputs x (the encoding, plus physics for residual)."""
    with torch.no_grad():
        return _split(model)[1](x)


def ntk_factors(model: nn.Module, x: torch.Tensor, method: Literal["auto", "layers", "jacobian"] = "auto",
                z: torch.Tensor | None = None) -> Factors:
    """Per-layer kernel factors of inputs x (already checked, model dtype); see the docstring.
    `z`: the network inputs of x if already computed (`network_inputs`)."""
    net = _split(model)[0]
    if z is None:
        z = network_inputs(model, x)
    layers = mlp_layers(net)
    if method == "layers" and layers is None:
        raise ValueError("method 'layers' needs a network of Linear/LeakyReLU/ReLU layers")
    if layers is not None and method in ("auto", "layers"):
        return _layer_factors(layers, z)
    return _jacobian_factors(net, z)


def kernel(fa: Factors, fb: Factors) -> torch.Tensor:
    """Unscaled NTK Gram matrix k(a, b) (Na, Nb) from two factor lists.

    A layer's factor is (δ, h): its kernel is (δ_a·δ_b)(h_a·h_b + 1) (weight and bias). δ may be
    a number c, meaning δ_a·δ_b = c for all pairs (the output layer, whose δ is all ones); h is
    None for materialized gradients, meaning the term is δ_a·δ_b alone.
    """
    out = None
    for (da, ha), (db, hb) in zip(fa, fb):
        if ha is None:
            term = da @ db.t()
        else:
            term = torch.mm(ha, hb.t()).add_(1.0)  # (addmm with a broadcast scalar copies slowly)
            term = term.mul_(da) if isinstance(da, float) else term.mul_(da @ db.t())
        out = term if out is None else out.add_(term)
    assert out is not None
    return out


def kernel_diag(f: Factors) -> torch.Tensor:
    """Unscaled k(a, a) for each row, (N,)."""
    out = None
    for d, h in f:
        dd = d if isinstance(d, float) else (d * d).sum(1)
        term = dd if h is None else dd * ((h * h).sum(1) + 1)
        out = term if out is None else out + term
    assert out is not None and isinstance(out, torch.Tensor)
    return out


def take(f: Factors, idx: Any) -> Factors:
    """The factors of a subset of rows."""
    return [(d if isinstance(d, float) else d[idx], None if h is None else h[idx]) for d, h in f]


def concat(fa: Factors, fb: Factors) -> Factors:
    return [(da if isinstance(da, float) else torch.cat([da, db]), None if ha is None else torch.cat([ha, hb]))
            for (da, ha), (db, hb) in zip(fa, fb)]


class UncertaintyModel:
    """The GP posterior of a trained model given a fixed training set, precomputed once.

    The planner asks for variances of thousands of candidate pushes against the same training
    set many times: the training-side factors, the scale and the Cholesky factor are kept.
    """

    def __init__(self, model: nn.Module, x_train: Any, sigma: float = SIGMA,
                 method: Literal["auto", "layers", "jacobian"] = "auto") -> None:
        _check_model(model)
        if not (isinstance(sigma, (int, float)) and sigma > 0 and np.isfinite(sigma)):
            raise ValueError(f"sigma must be a positive finite noise level, got {sigma!r}")
        xt = check_inputs(model, x_train, "x_train")
        if len(xt) == 0:
            raise ValueError("x_train is empty: the NTK is scaled by its mean diagonal over the training set")
        self.model, self.sigma, self.method = model, float(sigma), method
        self.dtype = xt.dtype
        self.train_factors = ntk_factors(model, xt, method)
        k_tt = kernel(self.train_factors, self.train_factors).double()
        mean_diag = float(torch.diagonal(k_tt).mean())
        if not mean_diag > 0:
            raise ValueError("the NTK is zero on the training set (all gradients vanish); cannot scale it")
        self.scale = 1.0 / mean_diag
        a = self.scale * k_tt + self.sigma**2 * torch.eye(len(xt), dtype=torch.float64)
        self.chol = torch.linalg.cholesky(a)
        eye = torch.eye(len(xt), dtype=torch.float64)
        self.chol_inv = torch.linalg.solve_triangular(self.chol, eye, upper=False)

    def factors(self, x: Any, name: str = "x_query") -> Factors:
        return ntk_factors(self.model, check_inputs(self.model, x, name), self.method)

    def whitened(self, fq: Factors) -> torch.Tensor:
        """L⁻¹ s k(T, q) (n_train, Nq) in float64: the training set's part of the posterior."""
        k_tq = kernel(self.train_factors, fq).double().mul_(self.scale)
        return self.chol_inv @ k_tq

    def variance_from_factors(self, fq: Factors) -> torch.Tensor:
        v = self.whitened(fq)
        prior = kernel_diag(fq).double().mul_(self.scale)
        return (prior - (v * v).sum(0)).clamp_min_(0.0)

    def variance(self, x_query: Any, chunk: int = 2048) -> torch.Tensor:
        """Posterior variance (N,) of the query inputs, in the model's dtype."""
        xq = check_inputs(self.model, x_query, "x_query")
        zq = network_inputs(self.model, xq)  # once for all chunks: the physics is many small ops
        out = [self.variance_from_factors(ntk_factors(self.model, xq[i : i + chunk], self.method, zq[i : i + chunk]))
               for i in range(0, len(xq), chunk)]
        return (torch.cat(out) if out else torch.zeros(0, dtype=torch.float64)).to(self.dtype)

    def prior_kernel(self, fa: Factors, fb: Factors) -> torch.Tensor:
        """Scaled prior kernel s k(a, b), float64."""
        return kernel(fa, fb).double().mul_(self.scale)

    def posterior_kernel(self, fa: Factors, fb: Factors) -> torch.Tensor:
        """k_T(a, b) = s k(a,b) − s k(a,T) A⁻¹ s k(T,b), float64."""
        return self.prior_kernel(fa, fb) - self.whitened(fa).t() @ self.whitened(fb)


def posterior_variance(model: nn.Module, x_train: Any, x_query: Any, sigma: float = SIGMA,
                       method: Literal["auto", "layers", "jacobian"] = "auto") -> torch.Tensor:
    """GP posterior variance [N] of x_query under the scaled empirical NTK of `model`
    conditioned on x_train with noise σ (see the module docstring). Inputs are in the model's
    own input space: canonical pushes for push models."""
    return UncertaintyModel(model, x_train, sigma, method).variance(x_query)
