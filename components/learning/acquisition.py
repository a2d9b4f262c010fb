"""Batch acquisition: which pool pushes to label next. Every strategy but `random` works on the
same kernel, the scaled empirical NTK of `components.learning.uncertainty` with noise σ.

  random     uniform without replacement (seeded).
  bald       the B largest posterior variances given the training set (no batch awareness).
  batchbald  greedy largest log-determinant of the batch's posterior covariance + σ²I, i.e.
             repeatedly take the largest posterior variance and condition on it (for a GP this
             is the greedy joint-information batch).
  bait       BAIT (Ash et al. 2021) in kernel form (Holzmüller et al. 2023), with the paper's
             change of summing over train ∪ pool: choose the batch S that minimizes
             Σ_{u ∈ train ∪ pool} k[train ∪ S](u, u). Greedy forward to `oversample`·B, then
             greedy backward removal to B ('forward_backward', the default: it is the algorithm
             of the BAIT paper, which the ActivePusher paper says it adopts; the authors' code ran
             the forward step only, available as mode='forward'). Removal is cheap here: it
             only needs the |S|×|S| matrices of the over-selected batch.
  badge      k-means++ seeding in the kernel's feature space (BADGE's gradient embedding), the
             training points as the initial centres: next point drawn ∝ squared distance.
  lcmd       largest-cluster maximum-distance (Holzmüller et al. 2023): assign every pool point
             to its nearest centre (train ∪ selected), take the cluster with the largest sum of
             squared distances, add its farthest point.
  coreset    greedy k-centre: the pool point farthest (kernel distance) from train ∪ selected.
Distances for badge, lcmd and coreset are those of the (scaled, prior) NTK feature space, as
in Holzmüller et al.; bald, batchbald and bait use the posterior given the training set.

Each is a `Strategy` subclass below, named as users type it, with its own options model (only
BAIT has options); `strategy(name, options)` builds one, `Strategy.select` runs it. All inputs are
checked before any kernel is computed. The physics-only model has no kernel: only `random` works
with it (others raise NoParametersError).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
import torch
from pydantic import Field
from torch import nn

from components.config import ConfigError, StrictModel, validate
from components.learning.models import mlp_layers
from components.learning.uncertainty import (
    SIGMA,
    Factors,
    NoParametersError,
    UncertaintyModel,
    _check_model,
    _split,
    augmented_weights,
    check_inputs,
    concat,
    kernel,
    kernel_diag,
    n_rows,
    network_inputs,
    packed_factors,
    packed_layout,
    take,
)
from components.threads import torch_threads

BaitMode = Literal["forward_backward", "forward"]
_CHUNK = 2048  # rows of a kernel block computed at once (bounds temporary memory)


class UnknownStrategyError(ConfigError):
    """A strategy name that is not one of STRATEGIES."""


class NoOptions(StrictModel):
    """The options of a strategy that takes none."""


class BaitOptions(StrictModel):
    """BAIT's variant: forward greedy to `oversample`·B then backward removal to B, or forward only."""

    mode: BaitMode = "forward_backward"
    oversample: Annotated[float, Field(ge=1)] = 2.0


class AcquisitionOptions(StrictModel):
    """How a batch is acquired: the GP noise and BAIT's variant. A sweep sets these as
    `learning.options.*` (flat names, so that a config's keys and hash stay those it always had);
    `LearningConfig` inherits them, so each is defined once."""

    sigma: Annotated[float, Field(gt=0)] = SIGMA  # σ_d, the GP noise of the NTK posterior
    bait_mode: BaitMode = BaitOptions.model_fields["mode"].default
    bait_oversample: Annotated[float, Field(ge=1)] = BaitOptions.model_fields["oversample"].default

    def strategy(self, name: str) -> Strategy:
        """The strategy `name` with the options these settings give it."""
        return strategy_class(name).from_settings(self)


class Strategy:
    """One way to choose the next batch: a name users type, an options model, and `select`.

    `select` makes every check before any kernel is computed and is deterministic given the seed;
    a subclass says what it needs (`needs_kernel`) and how it picks (`pick`)."""

    name: ClassVar[str]
    Options: ClassVar[type[StrictModel]] = NoOptions
    needs_kernel: ClassVar[bool] = True

    def __init__(self, options: StrictModel | None = None) -> None:
        self.options = options if options is not None else self.Options()
        if not isinstance(self.options, self.Options):
            raise TypeError(f"strategy {self.name!r} takes {self.Options.__name__}, got {type(self.options).__name__}")

    @classmethod
    def with_options(cls, options: dict[str, Any] | None = None) -> Strategy:
        """This strategy with `options` (defaults filled in); unknown or bad options are a ConfigError."""
        options = dict(options or {})
        allowed = cls.Options.model_fields
        extra = sorted(set(options) - set(allowed))
        if extra:
            raise ConfigError(f"strategy {cls.name!r} has no option(s) {extra}; its options: {sorted(allowed) or 'none'}")
        return cls(validate(cls.Options, options, source=f"{cls.name} options"))

    @classmethod
    def from_settings(cls, settings: AcquisitionOptions) -> Strategy:
        """This strategy with its options as a sweep or a learning config sets them."""
        return cls()

    def select(self, model: nn.Module, x_train: Any, x_pool: Any, batch_size: int, *,
               sigma: float = SIGMA, seed: int = 0) -> np.ndarray:
        """Indices (batch_size,) of distinct pool rows to label next.

        x_train and x_pool are in the model's input space (canonical pushes for push models).
        """
        if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
            raise ConfigError(f"batch_size must be a positive integer, got {batch_size!r}")
        if self.needs_kernel:
            _check_model(model)
        pool = check_inputs(model, x_pool, "x_pool") if self.needs_kernel or _has_params(model) else _rows(x_pool)
        if batch_size > len(pool):
            raise ConfigError(f"batch_size {batch_size} is larger than the pool ({len(pool)} pushes)")
        train = check_inputs(model, x_train, "x_train") if _has_params(model) else None
        idx = np.asarray(self.pick(model, x_train, train, pool, batch_size, sigma, np.random.default_rng(seed)),
                         dtype=np.int64)
        assert len(np.unique(idx)) == batch_size, "a strategy returned repeated indices"
        return idx

    def pick(self, model: nn.Module, x_train: Any, train: Any, pool: Any, b: int, sigma: float,
             rng: np.random.Generator) -> np.ndarray:
        """b distinct indices into the checked `pool` (`train`: the checked x_train, None for a
        model without parameters)."""
        raise NotImplementedError


class KernelStrategy(Strategy):
    """A strategy on the NTK posterior of the model given the training set (`UncertaintyModel`)."""

    def pick(self, model: nn.Module, x_train: Any, train: Any, pool: Any, b: int, sigma: float,
             rng: np.random.Generator) -> np.ndarray:
        um = UncertaintyModel(model, x_train, sigma)
        return self.pick_from(um, um.factors(pool, "x_pool"), b, rng, (pool, train))

    # the strategy's function of (um, pool factors, b, rng) below, for those that need nothing else
    rule: ClassVar[staticmethod[[UncertaintyModel, Factors, int, np.random.Generator], np.ndarray]]

    def pick_from(self, um: UncertaintyModel, fp: Factors, b: int, rng: np.random.Generator,
                  inputs: tuple[torch.Tensor, torch.Tensor]) -> np.ndarray:
        """b pool indices from the pool's factors `fp`; `inputs`: the checked (pool, train) pushes."""
        return type(self).rule(um, fp, b, rng)


def strategy_class(name: str) -> type[Strategy]:
    """The strategy users call `name`; UnknownStrategyError naming the known ones otherwise."""
    try:
        return _BY_NAME[name]
    except (KeyError, TypeError):
        raise UnknownStrategyError(f"unknown acquisition strategy {name!r}; known strategies: "
                                   f"{', '.join(STRATEGIES)}") from None


def strategy(name: str, options: dict[str, Any] | None = None) -> Strategy:
    """The strategy `name` with `options` (see `Strategy.with_options`)."""
    return strategy_class(name).with_options(options)


def select(strategy_: str | Strategy, model: nn.Module, x_train: Any, x_pool: Any, batch_size: int, *,
           sigma: float = SIGMA, seed: int = 0, **options: Any) -> np.ndarray:
    """`Strategy.select` of a strategy given by name and options (or given whole, with no options)."""
    if isinstance(strategy_, Strategy):
        if options:
            raise ConfigError(f"options {sorted(options)} go into the strategy, not beside it")
        chosen = strategy_
    else:
        chosen = strategy(strategy_, options)
    return chosen.select(model, x_train, x_pool, batch_size, sigma=sigma, seed=seed)


def _has_params(model: nn.Module) -> bool:
    return any(p.requires_grad for p in model.parameters())


def _rows(x: Any) -> np.ndarray:
    """For the parameterless model with random selection: a finite (N, 3) push matrix."""
    from components.learning.models import check_pushes

    return check_pushes(x, "x_pool")


# ---------------------------------------------------------------------------------------------
# helpers on the kernel


def _blocks(n: int, chunk: int = _CHUNK) -> list[slice]:
    return [slice(i, min(i + chunk, n)) for i in range(0, n, chunk)]


def _whitened_pool(um: UncertaintyModel, fp: Factors) -> torch.Tensor:
    """L⁻¹ s k(T, pool) (n_train, n_pool), computed once per selection (cached on `um`)."""
    v = getattr(um, "_pool_whitened", None)
    if v is None or v[0] is not fp:
        v = (fp, torch.cat([um.whitened(take(fp, s)) for s in _blocks(n_rows(fp))], 1))
        um._pool_whitened = v  # type: ignore[attr-defined]
    return v[1]


def _column(um: UncertaintyModel, fp: Factors, j: int, posterior: bool) -> torch.Tensor:
    """k(pool, pool_j) (prior or train-posterior), float64 (n_pool,)."""
    fj = take(fp, slice(j, j + 1))
    col = torch.cat([um.prior_kernel(take(fp, s), fj)[:, 0] for s in _blocks(n_rows(fp))])
    if posterior:
        vp = _whitened_pool(um, fp)
        col = col - vp.t() @ vp[:, j]
    return col


def _masked_argmax(score: torch.Tensor, taken: torch.Tensor) -> int:
    s = score.clone()
    s[taken] = -torch.inf
    return int(torch.argmax(s))


def _posterior_diag(um: UncertaintyModel, fp: Factors) -> torch.Tensor:
    return torch.cat([um.variance_from_factors(take(fp, s)) for s in _blocks(n_rows(fp))])


# ---------------------------------------------------------------------------------------------
# strategies


def _bald(um: UncertaintyModel, fp: Factors, b: int, rng: np.random.Generator) -> np.ndarray:
    var = _posterior_diag(um, fp)
    # stable sort: ties go to the lower index, so the choice is deterministic
    return torch.argsort(-var, stable=True)[:b].cpu().numpy()


def _batchbald(um: UncertaintyModel, fp: Factors, b: int, rng: np.random.Generator) -> np.ndarray:
    """Greedy log-det = pivoted Cholesky of the train-posterior kernel with noise σ²."""
    var = _posterior_diag(um, fp)
    n = len(var)
    taken = torch.zeros(n, dtype=torch.bool, device=var.device)
    cols: list[torch.Tensor] = []
    chosen = []
    s2 = um.sigma**2
    for _ in range(b):
        j = _masked_argmax(var, taken)
        chosen.append(j)
        taken[j] = True
        c = _column(um, fp, j, posterior=True)
        for e in cols:
            c = c - e * e[j]
        e = c / torch.sqrt(var[j] + s2)
        cols.append(e)
        var = (var - e * e).clamp_min(0.0)
    return np.array(chosen)


def _kernel_matvec(fa: Factors, fb: Factors, e: torch.Tensor) -> torch.Tensor:
    """k(a, b) @ e without forming k(a, b): per layer Σ_b (δ_a·δ_b)(h_a·h_b + 1) e_b
    = δ_aᵀ W h_a + δ_a·w with W = Σ_b e_b δ_b h_bᵀ and w = Σ_b e_b δ_b, a matrix of the
    layer's weight shape. Costs (|a| + |b|)·P multiply-adds as dense matmuls instead of a pass
    over an |a|×|b| matrix."""
    out = None
    for (da, ha), (db, hb) in zip(fa, fb):
        if hb is None or ha is None:  # materialized gradients (both sides or neither)
            term = da @ (db.t() @ e)
        elif isinstance(da, float):  # output layer: δ·δ' is the constant da
            term = da * (ha @ (hb.t() @ e) + e.sum())
        else:
            w_mat = db.t() @ (hb * e[:, None])  # (a, b)
            term = ((da @ w_mat) * ha).sum(1) + da @ (db.t() @ e)
        out = term if out is None else out + term
    assert out is not None
    return out


def posterior_row_sq(um: UncertaintyModel, fp: Factors, vp: torch.Tensor, vt: torch.Tensor,
                     tile: int = 512) -> torch.Tensor:
    """Σ_{u ∈ train ∪ pool} k_T(c, u)² for every pool point c (float64 (n_p,)), k_T the train-
    posterior kernel s k − vᵀv (v = L⁻¹ s k(T, ·): vp, vt), streamed over tiles of the symmetric
    pool × pool kernel (upper triangle only, never stored), kernel products in the model's dtype.
    This is BAIT's cost: ~|P|²/2 · 2·(463 + 100) FLOPs, GEMM-bound (a packed variant with fused
    tiles measured no faster, so the plain loop stays). In float32 the tiles' cancellation
    (s k − vᵀv) leaves some small rows ~10% off a float64 evaluation; the candidates BAIT picks
    have large rows: picks are tested equal to the float64 twin's and to the exact greedy."""
    n_p, scale = n_rows(fp), um.scale
    vp_m, vt_m = vp.to(um.dtype), vt.to(um.dtype)
    ft = um.train_factors
    tiles = _blocks(n_p, tile)
    row_sq = torch.zeros(n_p, dtype=torch.float64, device=vp.device)
    for s in tiles:
        blk = kernel(take(fp, s), ft).mul_(scale).sub_(vp_m[:, s].t() @ vt_m)
        row_sq[s] += (blk * blk).sum(1).double()
    for a, s in enumerate(tiles):
        fs = take(fp, s)
        for t in tiles[a:]:
            blk = kernel(fs, take(fp, t)).mul_(scale).sub_(vp_m[:, s].t() @ vp_m[:, t])
            sq = blk * blk
            row_sq[s] += sq.sum(1).double()
            if t.start != s.start:
                row_sq[t] += sq.sum(0).double()
    return row_sq


class PackedPoolKernel:
    """BAIT's row norms on an MLP (`posterior_row_sq`: the same numbers to float rounding, tested
    equal) from the packed, transposed factors of the pool and the training set
    (`components.learning.uncertainty.packed_factors`, in the model's dtype: each layer's δ and [h; 1] are
    contiguous row blocks and the ones row folds the bias term in).

    Fast because each tile of the posterior kernel s k − vᵀv is built in one buffer with no
    temporaries: it starts as the GEMM −v_sᵀ v_t, each hidden layer adds (δ_sᵀ δ_t) ⊙
    ([h;1]_sᵀ [h;1]_t) (two GEMMs into reused buffers, one `addcmul_`), the output layer is
    accumulated by its own GEMM (`addmm_`); the left side's rows carry the scale s (its δ rows,
    and the output layer's [h; 1] rows as s·c), so there is no `+ 1` and no scaling pass; the
    row and column sums of squares are `vecdot`s. About 7 passes over a tile instead of ~20 and
    no allocation per tile other than vecdot's product: measured ~7–10% faster on the bench's 9,000 pool
    (the rest is the GEMMs, which run near this core's GEMM rate at these shapes).

    The greedy step's kernel column and matvec stay the plain ones: packed versions (one GEMM
    for a column, two per layer for a matvec) measured 1.3× faster for the matvec but round
    differently in float32, and on the bench's pool that changed picks between near-tied
    candidates (there the float32 picks already differ from the float64 twin's: the tie is below
    float32's resolution), so they were not kept."""

    def __init__(self, um: UncertaintyModel, x_pool: torch.Tensor, x_train: torch.Tensor) -> None:
        """`x_pool`, `x_train`: the checked pushes (`check_inputs`)."""
        layers = mlp_layers(_split(um.model)[0])
        assert layers is not None
        self.height, self.blocks = packed_layout(layers)
        self.scale, dt = um.scale, um.dtype
        weights = augmented_weights(layers, dt)
        z_pool, z_train = network_inputs(um.model, x_pool), network_inputs(um.model, x_train)
        dev = z_pool.device
        self.q = packed_factors(layers, weights, z_pool.to(dt), torch.empty(self.height, len(z_pool), dtype=dt, device=dev))
        self.qt = packed_factors(layers, weights, z_train.to(dt),
                                 torch.empty(self.height, len(z_train), dtype=dt, device=dev))
        # the left side of the row norms' tiles, scaled, as rows (a tile's operand is a row block)
        ql = self.q.clone()
        for ds, hs, c in self.blocks:
            if ds is None:
                ql[hs] *= c * self.scale
            else:
                ql[ds] *= self.scale
        self.ql = ql.t().contiguous()

    def row_sq(self, vp: torch.Tensor, vt: torch.Tensor, tile: int = 512) -> torch.Tensor:
        """`posterior_row_sq`: Σ_{u ∈ train ∪ pool} k_T(c, u)² per pool point, float64 (n_p,)."""
        q, qt, ql, dt = self.q, self.qt, self.ql, self.q.dtype
        n_p, n_t = q.shape[1], qt.shape[1]
        nvp, vp_m, vt_m = -vp.t().to(dt).contiguous(), vp.to(dt), vt.to(dt)
        row_sq = torch.zeros(n_p, dtype=torch.float64, device=q.device)
        tiles = _blocks(n_p, tile)
        buf = [torch.empty(tile, max(tile, n_t), dtype=dt, device=q.device) for _ in range(3)]

        def posterior_tile(s: slice, right: torch.Tensor, v_right: torch.Tensor) -> torch.Tensor:
            """s k(pool_s, right) − v_sᵀ v_right, in the first buffer."""
            blk, t_d, t_h = (b[: s.stop - s.start, : right.shape[1]] for b in buf)
            torch.mm(nvp[s], v_right, out=blk)
            for ds, hs, _ in self.blocks:
                if ds is None:
                    blk.addmm_(ql[s, hs], right[hs])
                else:
                    blk.addcmul_(torch.mm(ql[s, ds], right[ds], out=t_d), torch.mm(ql[s, hs], right[hs], out=t_h))
            return blk

        with torch_threads(1 if q.device.type == "cpu" else 0):
            for s in tiles:
                blk = posterior_tile(s, qt, vt_m)
                row_sq[s] += torch.linalg.vecdot(blk, blk, dim=1).double()
            for a, s in enumerate(tiles):
                for t in tiles[a:]:
                    blk = posterior_tile(s, q[:, t], vp_m[:, t])
                    row_sq[s] += torch.linalg.vecdot(blk, blk, dim=1).double()
                    if t.start != s.start:
                        row_sq[t] += torch.linalg.vecdot(blk, blk, dim=0).double()
        return row_sq


def _bait(um: UncertaintyModel, fp: Factors, b: int, rng: np.random.Generator,
          mode: BaitMode = BaitOptions.model_fields["mode"].default,
          oversample: float = BaitOptions.model_fields["oversample"].default,
          inputs: tuple[torch.Tensor, torch.Tensor] | None = None) -> np.ndarray:
    """Minimize Σ_{u ∈ train ∪ pool} k[train ∪ S](u, u) over batches S (see module docstring).

    With K = k_T (the train-posterior kernel) and the selected points' conditioning kept as
    Cholesky columns E (|X| × j), X = train ∪ pool, adding candidate c lowers the objective by
    score(c) = Σ_u k_S(u, c)² / (k_S(c, c) + σ²), where
    Σ_u k_S(u, c)² = ‖K(c, X)‖² − 2 (K(P, X) E)_c·e(c) + e(c)ᵀ (EᵀE) e(c), e(c) = E at row c.
    The one expensive quantity, ‖K(c, X)‖² for every candidate, is streamed over cache-sized
    tiles of the symmetric pool × pool kernel (computed once, upper triangle only, never
    stored); K(P, X) e is a matvec in the gradient space (`_kernel_matvec`), so the |P|×|X|
    matrix is never held in memory. `inputs`: the checked pool and training pushes, for the
    fast row norms of an MLP (`PackedPoolKernel`); without, the plain `posterior_row_sq`.
    """
    n_p = n_rows(fp)
    ft = um.train_factors
    n_t = n_rows(ft)
    fx = concat(ft, fp)
    n_x = n_t + n_p
    s2, scale = um.sigma**2, um.scale
    vp = _whitened_pool(um, fp)  # float64 (n_t, n_p)
    vt = um.whitened(ft)
    vx = torch.cat([vt, vp], 1)
    var = _posterior_diag(um, fp)  # k_T(c, c) in float64
    if inputs is not None and mlp_layers(_split(um.model)[0]) is not None:
        row_sq = PackedPoolKernel(um, *inputs).row_sq(vp, vt)
    else:
        row_sq = posterior_row_sq(um, fp, vp, vt)

    def k_post_col(c: int) -> torch.Tensor:  # k_T(X, c), float64
        fc = take(fp, slice(c, c + 1))
        return torch.cat([um.prior_kernel(take(fx, s), fc)[:, 0] for s in _blocks(n_x)]) - vx.t() @ vp[:, c]

    def k_post_matvec(e: torch.Tensor) -> torch.Tensor:  # k_T(P, X) e, float64
        out = torch.cat([_kernel_matvec(take(fp, s), fx, e.to(um.dtype)) for s in _blocks(n_p, 16384)])
        return out.double() * scale - vp.t() @ (vx @ e)

    n_sel = b if mode == "forward" else min(n_p, max(b, int(round(oversample * b))))
    e_cols = torch.zeros(n_x, n_sel, dtype=torch.float64, device=vp.device)
    me = torch.zeros(n_p, n_sel, dtype=torch.float64, device=vp.device)  # K(P, X) E
    taken = torch.zeros(n_p, dtype=torch.bool, device=vp.device)
    chosen: list[int] = []
    cols: list[torch.Tensor] = []
    for j in range(n_sel):
        ep = e_cols[n_t:, :j]  # e_i(c) for every candidate c
        ete = e_cols[:, :j].t() @ e_cols[:, :j]
        num = row_sq - 2 * (me[:, :j] * ep).sum(1) + ((ep @ ete) * ep).sum(1)
        cur_var = (var - (ep * ep).sum(1)).clamp_min(0.0)
        score = num.clamp_min(0.0) / (cur_var + s2)
        c = _masked_argmax(score, taken)
        taken[c] = True
        chosen.append(c)
        kc = k_post_col(c)
        kc[n_t + c] = var[c]  # the float64 diagonal
        cols.append(kc)
        e = (kc - e_cols[:, :j] @ ep[c]) / torch.sqrt(cur_var[c] + s2)
        e_cols[:, j] = e
        me[:, j] = k_post_matvec(e)
    if mode == "forward" or n_sel == b:
        return np.array(chosen)
    # backward: drop points until b remain, each time the one whose removal costs least.
    # objective(S) = const − tr((K_SS + σ²I)⁻¹ Q_SS), K = k_T, Q = K_SX K_XS (|S|×|S|).
    k_xs = torch.stack(cols, 1)  # (n_x, |S|)
    sel = torch.tensor(chosen, device=k_xs.device)
    k_ss = k_xs[n_t + sel]
    k_ss = 0.5 * (k_ss + k_ss.t())
    q = k_xs.t() @ k_xs
    keep = list(range(len(chosen)))
    while len(keep) > b:
        best, best_val = keep[-1], -np.inf
        for r in keep:
            rest = [i for i in keep if i != r]
            a_mat = k_ss[rest][:, rest] + s2 * torch.eye(len(rest), dtype=torch.float64, device=k_ss.device)
            val = float(torch.trace(torch.linalg.solve(a_mat, q[rest][:, rest])))
            if val > best_val:
                best, best_val = r, val
        keep.remove(best)
    return np.array([chosen[i] for i in keep])


def _prior_diag(um: UncertaintyModel, f: Factors) -> torch.Tensor:
    return kernel_diag(f).double() * um.scale


def _sq_dist_to_train(um: UncertaintyModel, fp: Factors) -> tuple[torch.Tensor, torch.Tensor]:
    """Per pool point: squared kernel distance to the nearest training point, and its index."""
    dt = _prior_diag(um, um.train_factors)
    best, arg = [], []
    for s in _blocks(n_rows(fp)):
        fs = take(fp, s)
        d2 = _prior_diag(um, fs)[:, None] + dt[None, :] - 2 * um.prior_kernel(fs, um.train_factors)
        v, i = d2.min(1)
        best.append(v.clamp_min(0.0))
        arg.append(i)
    return torch.cat(best), torch.cat(arg)


def _sq_dist_to(um: UncertaintyModel, fp: Factors, dp: torch.Tensor, j: int) -> torch.Tensor:
    return (dp + dp[j] - 2 * _column(um, fp, j, posterior=False)).clamp_min(0.0)


def _coreset(um: UncertaintyModel, fp: Factors, b: int, rng: np.random.Generator) -> np.ndarray:
    return _grow_from_train(um, fp, b, lambda mind, taken: _masked_argmax(mind, taken))


def _badge(um: UncertaintyModel, fp: Factors, b: int, rng: np.random.Generator) -> np.ndarray:
    def draw(mind: torch.Tensor, taken: torch.Tensor) -> int:
        w = mind.clone()
        w[taken] = 0.0
        total = float(w.sum())
        if total > 0:
            return int(rng.choice(len(w), p=(w / total).cpu().numpy()))
        return int(rng.choice(np.flatnonzero(~taken.cpu().numpy())))  # every remaining point is a centre: any

    return _grow_from_train(um, fp, b, draw)


def _grow_from_train(um: UncertaintyModel, fp: Factors, b: int,
                     pick: Callable[[torch.Tensor, torch.Tensor], int]) -> np.ndarray:
    """Add b pool points one at a time, each picked from the squared kernel distances to the
    nearest of the training points and the points picked so far (coreset: the farthest;
    BADGE: k-means++ sampling proportional to that distance)."""
    dp = _prior_diag(um, fp)
    mind, _ = _sq_dist_to_train(um, fp)
    taken = torch.zeros(len(dp), dtype=torch.bool, device=dp.device)
    chosen = []
    for _ in range(b):
        j = pick(mind, taken)
        chosen.append(j)
        taken[j] = True
        mind = torch.minimum(mind, _sq_dist_to(um, fp, dp, j))
    return np.array(chosen)


def _lcmd(um: UncertaintyModel, fp: Factors, b: int, rng: np.random.Generator) -> np.ndarray:
    dp = _prior_diag(um, fp)
    mind, centre = _sq_dist_to_train(um, fp)
    n_t = n_rows(um.train_factors)
    taken = torch.zeros(len(dp), dtype=torch.bool, device=dp.device)
    chosen = []
    for k in range(b):
        d = mind.clone()
        d[taken] = 0.0
        sizes = torch.zeros(n_t + b, dtype=torch.float64, device=d.device).index_add_(0, centre, d)
        big = int(torch.argmax(sizes))
        in_big = (centre == big) & ~taken
        if not bool(in_big.any()) or float(sizes[big]) <= 0:  # all remaining points sit on centres
            j = int(np.flatnonzero(~taken.cpu().numpy())[0])
        else:
            j = _masked_argmax(torch.where(in_big, d, -torch.inf), taken)
        chosen.append(j)
        taken[j] = True
        dj = _sq_dist_to(um, fp, dp, j)
        closer = dj < mind
        centre = torch.where(closer, n_t + k, centre)
        mind = torch.minimum(mind, dj)
    return np.array(chosen)


# ---------------------------------------------------------------------------------------------
# the strategies users name


class Random(Strategy):
    """Uniform without replacement: needs no kernel, so it also runs the physics-only model."""

    name = "random"
    needs_kernel = False

    def pick(self, model: nn.Module, x_train: Any, train: Any, pool: Any, b: int, sigma: float,
             rng: np.random.Generator) -> np.ndarray:
        return rng.choice(len(pool), size=b, replace=False)


class Bait(KernelStrategy):
    name = "bait"
    Options = BaitOptions

    @classmethod
    def from_settings(cls, settings: AcquisitionOptions) -> Strategy:
        return cls(BaitOptions(mode=settings.bait_mode, oversample=settings.bait_oversample))

    def pick_from(self, um: UncertaintyModel, fp: Factors, b: int, rng: np.random.Generator,
                  inputs: tuple[torch.Tensor, torch.Tensor]) -> np.ndarray:
        opts = self.options
        assert isinstance(opts, BaitOptions)
        # BAIT's fast kernel operations start from the network's inputs (`PackedPoolKernel`)
        return _bait(um, fp, b, rng, mode=opts.mode, oversample=opts.oversample, inputs=inputs)


class Bald(KernelStrategy):
    name = "bald"
    rule = staticmethod(_bald)


class BatchBald(KernelStrategy):
    name = "batchbald"
    rule = staticmethod(_batchbald)


class Badge(KernelStrategy):
    name = "badge"
    rule = staticmethod(_badge)


class Lcmd(KernelStrategy):
    name = "lcmd"
    rule = staticmethod(_lcmd)


class Coreset(KernelStrategy):
    name = "coreset"
    rule = staticmethod(_coreset)


_BY_NAME: dict[str, type[Strategy]] = {c.name: c for c in (Random, Bait, Bald, BatchBald, Badge, Lcmd, Coreset)}
STRATEGIES = tuple(_BY_NAME)  # the names users type, in the order help and errors list them


__all__ = ["STRATEGIES", "Strategy", "AcquisitionOptions", "BaitOptions", "select", "strategy",
           "strategy_class", "NoParametersError", "UnknownStrategyError"]
