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
Push models (components.learning.models.PushModel) are differentiated through their network only: the
encoding and the physics base have no parameters, so they do not change the gradient.

The posterior variance (`UncertaintyModel.variance`) of our MLPs goes through one fast
function, `packed_variance` (its docstring says why it is fast; tested equal to the plain
formula `variance_from_factors(exact=True)`). What depends only on the training set — the
training factors, the scale, the Cholesky factor and s L⁻¹ — is computed once per
UncertaintyModel, which the planner keeps per model and training set.

Precision: the variance is a difference of two numbers of order one (prior ≈ 1, explained ≈
1 − 5e-5), so relative errors of the kernel are amplified ~10⁴×. Measured against the float64
twin model (same weights): kernel products accumulated in float32 were 3.6e-2 off (relative,
elementwise), so `variance` runs the network's pass for the query and training factors and
everything after it in float64 (7e-7 off; the GP solve is float64 in any case). float32 is
offered only for ranking candidates (`precision="float32"`, measured in the tests). `kernel`,
used by the acquisition strategies for pool distances and BAIT's tiles, keeps the model's dtype.
A float32 network pass with a float64 kernel after it is accurate enough (rounding the factors
is the exact posterior of a slightly perturbed gradient, which does not break the cancellation:
measured 2.0–2.8e-6 off for both nets, 10 and 100 training pushes, against 6–10e-7 for float64),
but it measured only ~1–2% faster on this CPU (the factor pass is ~25% of the time and the copy
to float64 eats most of what float32 GEMMs save), so the fast path stays float64 throughout.

The physics-only model has no parameters, hence no NTK: it is refused with NoParametersError
(a UserError, so the CLI prints it cleanly) rather than reported as "certain everywhere".
"""

from __future__ import annotations

from typing import Any, Literal, NamedTuple

import numpy as np
import torch
from torch import nn

from components.errors import UserError
from components.learning.models import PushModel, check_pushes, mlp_layers
from components.threads import torch_threads

SIGMA = 0.005  # the paper's σ_d
Factors = list[tuple[Any, torch.Tensor | None]]  # per layer (δ or a constant δ·δ, h) or (G, None)


class NoParametersError(UserError):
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
    dtype, device = _model_dtype(model), _params(model)[0].device
    if isinstance(model, PushModel):
        return torch.as_tensor(check_pushes(x, name), dtype=dtype, device=device)
    xt = x if isinstance(x, torch.Tensor) else torch.as_tensor(np.asarray(x, dtype=np.float64))
    if xt.ndim != 2:
        raise ValueError(f"{name} must be a matrix (N, d), got shape {tuple(xt.shape)}")
    width = _input_width(model)
    if width is not None and xt.shape[1] != width:
        raise ValueError(f"{name} has width {xt.shape[1]}, but the model takes inputs of width {width}")
    if not torch.isfinite(xt).all():
        row = int(torch.nonzero(~torch.isfinite(xt).all(1))[0])
        raise ValueError(f"{name}: row {row} contains NaN or infinity")
    return xt.to(device=device, dtype=dtype)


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
        if ha is None or hb is None:  # both or neither: the two sides have one layout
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
    return [(da if isinstance(da, float) else torch.cat([da, db]),
             None if ha is None or hb is None else torch.cat([ha, hb]))
            for (da, ha), (db, hb) in zip(fa, fb)]


def n_rows(f: Factors) -> int:
    """How many inputs a factor list describes."""
    for d, h in f:
        if not isinstance(d, float):
            return len(d)
        if h is not None:
            return len(h)
    raise ValueError("empty factors")


Blocks = list[tuple[slice | None, slice, float]]  # per layer: columns of δ (None: constant c), of [h, 1]; c


def _float64(f: Factors) -> Factors:
    return [(d if isinstance(d, float) else d.double(), None if h is None else h.double()) for d, h in f]


Layers = list[tuple[nn.Linear, float | None]]  # `mlp_layers`: (linear, slope of its activation or None)


def packed_layout(layers: Layers) -> tuple[int, Blocks]:
    """Rows of the packed factor matrix (`packed_factors`) of an MLP: [δ₁; h₁ 1; δ₂; h₂ 1; …; h_L 1]
    (h_l: layer l's input, δ_l = ∂Σf/∂z_l; the output layer's δ is all ones, so it has no rows and
    its δ·δ is the constant c = out_features). Returns the height and per layer (δ rows or None,
    [h, 1] rows, c)."""
    blocks: Blocks = []
    w = 0
    for i, (lin, _) in enumerate(layers):
        last = i == len(layers) - 1
        ds = None if last else slice(w, w + lin.out_features)
        w = w if ds is None else ds.stop
        hs = slice(w, w + lin.in_features + 1)
        w = hs.stop
        blocks.append((ds, hs, float(lin.out_features) if last else 1.0))
    return w, blocks


def block_rows(layers: Layers) -> list[int]:
    """The rows of each block of the packed factors, in order (each layer's δ, then its [h, 1]):
    the inner dimension of every kernel product against them."""
    _, blocks = packed_layout(layers)
    return [sl.stop - sl.start for ds, hs, _ in blocks for sl in (ds, hs) if sl is not None]


def augmented_weights(layers: Layers, dtype: torch.dtype) -> list[torch.Tensor]:
    """[W | b] per layer in `dtype`: applied to [h; 1] it is the layer's pre-activation."""
    return [torch.cat([lin.weight.detach(), lin.bias.detach()[:, None]], 1).to(dtype) for lin, _ in layers]


class _Workspace:
    """The buffers one chunk of `packed_variance` writes into, allocated once per call: the
    packed factors (height × chunk), each layer's pre-activation and backward product, and the
    (n_train × chunk) kernel, two GEMM outputs and the whitened kernel. Every GEMM and
    elementwise op of a chunk writes into these (`out=`), so a chunk allocates nothing."""

    def __init__(self, layers: Layers, height: int, n_train: int, chunk: int, dtype: torch.dtype,
                 device: torch.device) -> None:
        def mat(rows: int) -> torch.Tensor:
            return torch.empty(rows, chunk, dtype=dtype, device=device)

        self.q = mat(height)
        self.pre = [mat(lin.out_features) for lin, _ in layers]
        self.back = [mat(lin.in_features) for lin, _ in layers]
        self.k, self.t_h, self.t_d, self.v = mat(n_train), mat(n_train), mat(n_train), mat(n_train)

    def first(self, nc: int) -> _Workspace:
        """The same buffers cut to the first nc columns (the last, partial chunk)."""
        w = _Workspace.__new__(_Workspace)
        for name, val in vars(self).items():
            setattr(w, name, [b[:, :nc] for b in val] if isinstance(val, list) else val[:, :nc])
        return w


@torch.no_grad()
def packed_factors(layers: Layers, weights: list[torch.Tensor], z: torch.Tensor, out: torch.Tensor,
                   work: _Workspace | None = None) -> torch.Tensor:
    """Layer factors of network inputs z (n, d), transposed and stacked into out (W, n) in
    `packed_layout` order: one forward pass (z_l = [W|b]_l [h_l; 1], written straight into the
    next block's rows) and one backward pass of δ (δ_l = φ'(z_l) ⊙ W_{l+1}ᵀ δ_{l+1}), every
    operation writing into its rows of `out` (column-batched: the rows of a block are contiguous,
    which the GEMMs below want). Computed in out's dtype. `work`: buffers for the intermediates
    (`packed_variance` passes its own; without, they are allocated)."""
    _, blocks = packed_layout(layers)
    n = z.shape[0]
    pre: list[Any] = [None] * len(layers) if work is None else work.pre
    back: list[Any] = [None] * len(layers) if work is None else work.back
    first = blocks[0][1]
    out[first.start : first.stop - 1] = z.t()
    for _, hs, _ in blocks:
        out[hs.stop - 1] = 1.0
    for i, ((_, hs, _), (_, slope), w) in enumerate(zip(blocks, layers, weights)):
        if slope is None:  # the output layer: its pre-activation is not a factor
            break
        nxt = blocks[i + 1][1]
        pre[i] = zl = torch.mm(w, out[hs], out=pre[i])
        torch._C._nn.leaky_relu(zl, slope, out=out[nxt.start : nxt.stop - 1])
    # δ of the last hidden layer: W_Lᵀ 1 (the output's δ is all ones), through φ'
    g = weights[-1][:, :-1].sum(0)[:, None].expand(-1, n)
    for i in range(len(layers) - 2, -1, -1):
        ds = blocks[i][0]
        assert ds is not None
        torch.ops.aten.leaky_relu_backward.grad_input(g, pre[i], layers[i][1], False, grad_input=out[ds])
        if i > 0:
            g = torch.mm(weights[i][:, :-1].t(), out[ds], out=back[i])
    return out


def default_chunk(dtype: torch.dtype) -> int:
    """`packed_variance`'s queries per chunk: 1,024 in float64, 2,048 in float32 (see there)."""
    return 8192 // torch.empty(0, dtype=dtype).element_size()


def packed_variance(layers: Layers, weights: list[torch.Tensor], z: torch.Tensor,
                    train: list[tuple[torch.Tensor | None, torch.Tensor]], w_t: torch.Tensor, scale: float,
                    chunk: int | None = None) -> torch.Tensor:
    """Posterior variance (N,) of network inputs z (N, d) of an MLP, in the weights' dtype.

    The same number as `UncertaintyModel.variance_from_factors(f, exact=True)` (the plain
    formula; tested equal). Fast because, per chunk of queries:
      * the factors are computed transposed (`packed_factors`) into one reused buffer laid out as
        the GEMMs want them: each layer's δ and [h; 1] are contiguous row blocks;
      * each layer's kernel term is two GEMMs, train (n_t × k) @ block (k × chunk) — the
        orientation MKL runs fastest for these skinny shapes, at its full matmul rate (measured:
        the kernel's GEMMs are ~90% of the time of the kernel step) — against the training
        side's factors, stored contiguous with the output layer's constant folded in (`train`:
        per layer (δ_T or None, c [h_T, 1])); the ones row folds in the bias term, and the
        Hadamard product and the sum over layers are one `addcmul_` per layer (the first layer's
        δ GEMM writes the kernel itself, so there is no zeroing pass);
      * the scale and the whitening are one precomputed matrix w_t = s L⁻¹: V = w_t K_Tq,
        var = s k(q,q) − ‖V‖²;
      * the prior diagonal k(q, q) = Σ_l ‖δ_l‖² ‖[h_l, 1]‖² and ‖V‖² are column dot products
        (`vecdot`; it forms the product and sums it, ~10% of the time in float32 — measured the
        fastest of vecdot, mul-and-sum and the squared `vector_norm`, which is 14× slower along
        dim 0);
      * on CPU it runs on one intra-op thread (`components.threads.torch_threads`): each of its
        ~60 small ops per chunk ends in a thread barrier, and on this shared 2-core host a barrier
        costs a scheduler slice whenever the sibling thread is descheduled — measured 8× slower
        on 2 threads than on one at load 3.6 (10,000 candidates, median of 12) and 26× at load
        14.8 (500 candidates); the GEMMs run at this core's full float64 rate on one thread;
      * every GEMM and elementwise op writes into buffers allocated once per call (`_Workspace`),
        and the chunk (default 1,024 columns in float64, 2,048 in float32: its ~6 MB of buffers
        stay in this machine's 16 MB L3; measured faster than half or twice that) keeps the
        intermediates in cache.
    All of it in the weights' dtype: float64 for the posterior itself (it cancels ~4 digits, see
    the module docstring), float32 where only a ranking is needed (`UncertaintyModel(precision=)`).
    """
    height, blocks = packed_layout(layers)
    dev, dt = w_t.device, weights[0].dtype
    n, n_t = len(z), w_t.shape[0]
    chunk = chunk or default_chunk(dt)
    out = torch.empty(n, dtype=dt, device=dev)
    full = _Workspace(layers, height, n_t, min(chunk, n), dt, dev)
    side = _TrainingSide(train, w_t, scale)
    with torch_threads(1 if dev.type == "cpu" else 0):
        for i in range(0, n, chunk):
            _packed_chunk(layers, weights, blocks, z[i : i + chunk].to(dt), side, full, out[i : i + chunk])
    return out.clamp_min_(0.0)


class _TrainingSide(NamedTuple):
    """What every chunk of `packed_variance` is conditioned on, the same for all of them: the
    training side's factors per layer (δ_T or None, c [h_T, 1]), the whitening w_t = s L⁻¹ and the scale s."""

    train: list[tuple[torch.Tensor | None, torch.Tensor]]
    w_t: torch.Tensor
    scale: float


def _packed_chunk(layers: Layers, weights: list[torch.Tensor], blocks: Blocks, zc: torch.Tensor,
                  side: _TrainingSide, full: _Workspace, out: torch.Tensor) -> None:
    """One chunk of `packed_variance`: its posterior variances (unclamped) into out."""
    train, w_t, scale = side
    nc = len(zc)
    work = full if nc == full.q.shape[1] else full.first(nc)
    q = packed_factors(layers, weights, zc, work.q, work)
    kc, t_h, t_d = work.k, work.t_h, work.t_d
    started = False
    for (ds, hs, _), (dtr, htr) in zip(blocks, train):
        hh = torch.mm(htr, q[hs], out=t_h)
        if ds is None:
            kc.add_(hh) if started else kc.copy_(hh)
        elif dtr is None:
            raise AssertionError("a hidden layer's training δ is missing")
        elif not started:
            torch.mm(dtr, q[ds], out=kc).mul_(hh)
            started = True
        else:
            kc.addcmul_(torch.mm(dtr, q[ds], out=t_d), hh)
    prior = None  # k(q, q)
    for ds, hs, c in blocks:
        term = torch.linalg.vecdot(q[hs], q[hs], dim=0)
        term.mul_(c) if ds is None else term.mul_(torch.linalg.vecdot(q[ds], q[ds], dim=0))
        prior = term if prior is None else prior.add_(term)
    assert prior is not None
    v = torch.mm(w_t, kc, out=work.v)
    out.copy_(prior.mul_(scale).sub_(torch.linalg.vecdot(v, v, dim=0)))


def variance_flops(layers: Layers, n_train: int) -> dict[str, int]:
    """Floating-point operations per query that this method needs (multiply-add = 2): the factor
    pass (forward, and backward for δ), the kernel against the training set (every packed row
    meets every training point once), the whitening (a triangular solve: n_train² — our dense
    GEMM with s L⁻¹ does twice that, which shows in the fraction of the limit), the prior
    diagonal."""
    height, _ = packed_layout(layers)
    forward = sum(2 * lin.out_features * (lin.in_features + 1) for lin, _ in layers)
    backward = sum(2 * lin.out_features * lin.in_features for lin, _ in layers[1:-1])
    return {"factors": forward + backward, "kernel": 2 * n_train * height, "whitening": n_train * n_train,
            "prior": 2 * height}


class UncertaintyModel:
    """The GP posterior of a trained model given a fixed training set, precomputed once.

    The planner asks for variances of thousands of candidate pushes against the same training
    set many times: the training-side factors, the scale and the Cholesky factor are kept.
    """

    def __init__(self, model: nn.Module, x_train: Any, sigma: float = SIGMA,
                 method: Literal["auto", "layers", "jacobian"] = "auto",
                 precision: Literal["float64", "float32"] = "float64") -> None:
        """`precision`: what the fast path's query-side arithmetic runs in. float64 (default) is
        the posterior to ~1e-6 relative; float32 is ~2× faster and off by ~0.2% (median) and up to
        ~6% relative where the variance is small, while the lowest of 5 candidates is the same
        one 99.6% of the time (measured in tests/components/test_uncertainty.py) — enough to rank candidates
        (the planner's active sampling), not to report variances. The training
        side's Cholesky is float64 either way."""
        if precision not in ("float64", "float32"):
            raise ValueError(f"precision must be 'float64' or 'float32', got {precision!r}")
        _check_model(model)
        if not (isinstance(sigma, (int, float)) and sigma > 0 and np.isfinite(sigma)):
            raise ValueError(f"sigma must be a positive finite noise level, got {sigma!r}")
        xt = check_inputs(model, x_train, "x_train")
        if len(xt) == 0:
            raise ValueError("x_train is empty: the NTK is scaled by its mean diagonal over the training set")
        self.model, self.sigma, self.method = model, float(sigma), method
        self.dtype = xt.dtype
        self.train_factors = ntk_factors(model, xt, method)
        # the fast path (our MLPs): float64 weights and the training side's packed factors, once
        layers = mlp_layers(_split(model)[0]) if method in ("auto", "layers") else None
        packed = None
        if layers is not None:
            weights = augmented_weights(layers, torch.float64)
            zt = network_inputs(model, xt).double()
            height, blocks = packed_layout(layers)
            p = packed_factors(layers, weights, zt, torch.empty(height, len(zt), dtype=torch.float64, device=zt.device))
            packed = [(None if ds is None else p[ds].t().contiguous(), (p[hs] * c).t().contiguous())
                      for ds, hs, c in blocks]
            k_tt = sum((1.0 if dtr is None else dtr @ dtr.t()) * (htr @ p[hs]) for (dtr, htr), (_, hs, _) in
                       zip(packed, blocks))  # the fast path's own K_TT, so both sides agree to float64
        else:
            k_tt = kernel(_float64(self.train_factors), _float64(self.train_factors))  # accumulated in float64
        assert isinstance(k_tt, torch.Tensor)
        mean_diag = float(torch.diagonal(k_tt).mean())
        if not mean_diag > 0:
            raise ValueError("the NTK is zero on the training set (all gradients vanish); cannot scale it")
        self.scale = 1.0 / mean_diag
        eye = torch.eye(len(xt), dtype=torch.float64, device=k_tt.device)
        self.chol = torch.linalg.cholesky(self.scale * k_tt + self.sigma**2 * eye)
        self.chol_inv = torch.linalg.solve_triangular(self.chol, eye, upper=False)
        self._fast: tuple[Layers, list[torch.Tensor], list[tuple[torch.Tensor | None, torch.Tensor]],
                          torch.Tensor] | None = None
        if layers is not None and packed is not None:
            fd = torch.float64 if precision == "float64" else torch.float32
            self._fast = (layers, [w.to(fd) for w in weights], [(None if a is None else a.to(fd), b.to(fd)) for a, b in packed],
                          (self.chol_inv * self.scale).to(fd).contiguous())

    def factors(self, x: Any, name: str = "x_query") -> Factors:
        return ntk_factors(self.model, check_inputs(self.model, x, name), self.method)

    def whitened(self, fq: Factors) -> torch.Tensor:
        """L⁻¹ s k(T, q) (n_train, Nq) in float64: the training set's part of the posterior."""
        k_tq = kernel(self.train_factors, fq).double().mul_(self.scale)
        return self.chol_inv @ k_tq

    def variance_from_factors(self, fq: Factors, exact: bool = False) -> torch.Tensor:
        """The plain formula diag(s K_qq) − ‖L⁻¹ s K_Tq‖², float64 GP algebra. With `exact`,
        the kernel is accumulated in float64 too (the reference); without, in the model's dtype
        (what the acquisition strategies rank with)."""
        if exact:
            fq = _float64(fq)
            v = self.chol_inv @ kernel(_float64(self.train_factors), fq).mul_(self.scale)
        else:
            v = self.whitened(fq)
        prior = kernel_diag(fq).double().mul_(self.scale)
        return (prior - (v * v).sum(0)).clamp_min_(0.0)

    def variance(self, x_query: Any, chunk: int | None = None) -> torch.Tensor:
        """Posterior variance (N,) of the query inputs, in the model's dtype (computed in `precision`).
        On CPU on one intra-op thread, the network's inputs included (see `packed_variance`)."""
        with torch_threads(1 if _params(self.model)[0].device.type == "cpu" else 0):
            xq = check_inputs(self.model, x_query, "x_query")
            return self.variance_of_inputs(xq, network_inputs(self.model, xq), chunk)

    def variance_of_inputs(self, xq: torch.Tensor, zq: torch.Tensor, chunk: int | None = None) -> torch.Tensor:
        """`variance` of checked queries xq (`check_inputs`) whose network inputs zq
        (`network_inputs`) the caller has already computed: a caller that also needs the
        model's prediction for some of them (the planner's active sampler) pays for the encoding
        and the physics once."""
        if self._fast is not None:
            layers, weights, train, w_t = self._fast
            return packed_variance(layers, weights, zq, train, w_t, self.scale, chunk).to(self.dtype)
        c = chunk or 2048
        out = [self.variance_from_factors(ntk_factors(self.model, xq[i : i + c], self.method, zq[i : i + c]),
                                          exact=True) for i in range(0, len(xq), c)]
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
