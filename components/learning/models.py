"""Push-effect models: a plain MLP, the residual-physics model of the paper, and the analytical
model alone; training, prediction and checkpoints.

Every model maps CANONICAL pushes u = (side, offset, distance) (N, 3) to effects ΔT (N, 3) in
the object's start frame. The encoding (`components.push.encode`) and, for `residual`, the
analytical prediction are computed inside the module, so callers (the planner, the NTK, the
acquisition functions) never have to know how a model sees a push.

Each learned model is split into three parts so that both training and the NTK can skip work
that does not depend on the network's parameters:
  features(u)  the network's input (encoding, plus the physics prediction for `residual`)
  base(u)      what is added to the network's output (zero, or the physics prediction)
  net          an `nn.Sequential` of Linear / LeakyReLU layers
forward(u) = base(u) + net(features(u)). Training precomputes features and base once per fit.
"""

from __future__ import annotations

import io
import math
import re
import time
from pathlib import Path
from typing import Annotated, Any, Literal, NotRequired, TypedDict, cast

import numpy as np
import torch
from pydantic import Field
from torch import nn

from components import push as push_mod
from components.config import ConfigError, StrictModel
from components.paths import PathError, require_file
from components.physics import C_RATIO, C_RATIO_MAX, push_physics
from components.se2 import W_ORIENTATION, position_error, rotation_error, se2_error
from components.threads import torch_threads

MODEL_KINDS = ("mlp", "residual", "physics")
PosInt = Annotated[int, Field(gt=0)]
PosFloat = Annotated[float, Field(gt=0)]


class ModelConfig(StrictModel):
    """The network and the analytical model it may sit on (the paper's defaults)."""

    hidden: list[PosInt] = Field(default_factory=lambda: [32, 64, 64, 32, 32])
    negative_slope: Annotated[float, Field(ge=0, lt=1)] = 0.01  # LeakyReLU; torch's default
    c_ratio: Annotated[float, Field(gt=0, le=C_RATIO_MAX)] = C_RATIO  # Lynch's frictional moment/force ratio for the physics part
    dtype: Literal["float32", "float64"] = "float32"
    # how the network sees a push (components.push.encode): 'raw' is the authors' (side/4, offset
    # fraction, distance in m, plus the raw physics prediction for `residual`); 'onehot' is a
    # one-hot side with offset and distance scaled to order one (plus the physics prediction
    # scaled alike). Chosen by measurement: README, "Model input encoding" (onehot: 15 % lower error).
    encoding: Literal["raw", "onehot"] = "onehot"


class TrainingConfig(StrictModel):
    """Adam with a plateau schedule on the training loss, as in the paper and its code."""

    lr: PosFloat = 1e-3
    batch_size: PosInt = 20  # the paper's mini-batch; the authors' script used 10
    epochs: PosInt = 1000
    plateau_patience: Annotated[int, Field(ge=0)] = 20
    plateau_factor: Annotated[float, Field(gt=0, lt=1)] = 0.5
    weight_decay: Annotated[float, Field(ge=0)] = 0.0
    w_o: Annotated[float, Field(ge=0)] = W_ORIENTATION  # SE(2) loss weight of |Δθ|


def _dtype(name: str) -> torch.dtype:
    return torch.float64 if name == "float64" else torch.float32


def make_mlp(width_in: int, hidden: list[int], width_out: int, negative_slope: float) -> nn.Sequential:
    """Linear → LeakyReLU → … → Linear; the structure the fast NTK recognizes."""
    layers: list[nn.Module] = []
    w = width_in
    for h in hidden:
        layers += [nn.Linear(w, h), nn.LeakyReLU(negative_slope)]
        w = h
    layers.append(nn.Linear(w, width_out))
    return nn.Sequential(*layers)


class PushModel(nn.Module):
    """Base of the push models: canonical pushes in, ΔT out; see the module docstring."""

    kind: str = ""
    net: nn.Module  # the parameterized part (set by the learned models)

    def __init__(self, size_xy: Any, config: ModelConfig) -> None:
        super().__init__()
        self.size_xy = (float(size_xy[0]), float(size_xy[1]))
        self.config = config
        self.dtype = _dtype(config.dtype)

    def _pushes(self, u: Any) -> torch.Tensor:
        ut = u if isinstance(u, torch.Tensor) else torch.as_tensor(np.asarray(u, dtype=np.float64))
        if ut.ndim != 2 or ut.shape[-1] != 3:
            raise ValueError(f"pushes must have shape (N, 3) as (side, offset, distance), got {tuple(ut.shape)}")
        return ut.to(self.dtype)

    def physics(self, u: torch.Tensor) -> torch.Tensor:
        """The analytical prediction; the last few inputs' results are kept, because callers
        ask for the same pushes repeatedly (features and base in training; prediction, then
        uncertainty of the same candidates in the planner) and the comparison is far cheaper
        than the trigonometry."""
        if u.requires_grad:  # differentiating w.r.t. the push itself: no sharing of graphs
            return push_physics(u, self.size_xy, c_ratio=self.config.c_ratio)
        cache: list[tuple[torch.Tensor, torch.Tensor]] = self.__dict__.setdefault("_phys_cache", [])
        for key, val in cache:
            if key.shape == u.shape and key.dtype == u.dtype and torch.equal(key, u):
                return val
        val = push_physics(u, self.size_xy, c_ratio=self.config.c_ratio)
        cache.insert(0, (u.detach().clone(), val))
        del cache[4:]
        return val

    def __getstate__(self) -> dict[str, Any]:
        """Pickled (Ray, deepcopy) without the physics cache: it is only a speed-up."""
        state = super().__getstate__() if hasattr(super(), "__getstate__") else self.__dict__
        return {k: v for k, v in dict(state).items() if k != "_phys_cache"}

    def features(self, u: Any) -> torch.Tensor:  # pragma: no cover - overridden
        raise NotImplementedError

    def base(self, u: Any) -> torch.Tensor:  # pragma: no cover - overridden
        raise NotImplementedError

    def head(self, x: torch.Tensor, base: torch.Tensor) -> torch.Tensor:
        """The parameterized part applied to precomputed features."""
        return base + self.net(x)

    def forward(self, u: Any) -> torch.Tensor:
        u = self._pushes(u)
        return self.head(self.features(u), self.base(u))


class MLPModel(PushModel):
    """The baseline: a network from the encoded push straight to ΔT."""

    kind = "mlp"

    def __init__(self, size_xy: Any, config: ModelConfig) -> None:
        super().__init__(size_xy, config)
        width = push_mod.INPUT_WIDTH[config.encoding]
        self.net = make_mlp(width, list(config.hidden), 3, config.negative_slope).to(self.dtype)

    def features(self, u: Any) -> torch.Tensor:
        return push_mod.encode(self._pushes(u), self.config.encoding)

    def base(self, u: Any) -> torch.Tensor:
        return torch.zeros(len(u), 3, dtype=self.dtype)


# With the one-hot encoding the physics prediction enters the network scaled to order one like
# the encoded push; with the raw encoding it enters raw (metres, radians), as the authors fed it.
_PHYS_SCALE = {"onehot": (push_mod.DEFAULT_BOUNDS.distance_max, push_mod.DEFAULT_BOUNDS.distance_max, 1.0),
               "raw": (1.0, 1.0, 1.0)}


class ResidualModel(PushModel):
    """The paper's model: the network sees (push, physics prediction) and outputs a correction
    that is added to the physics prediction, so with little data it starts from physics."""

    kind = "residual"
    _phys_scale: torch.Tensor  # a buffer

    def __init__(self, size_xy: Any, config: ModelConfig) -> None:
        super().__init__(size_xy, config)
        width = push_mod.INPUT_WIDTH[config.encoding] + 3
        self.net = make_mlp(width, list(config.hidden), 3, config.negative_slope).to(self.dtype)
        self.register_buffer("_phys_scale", torch.tensor(_PHYS_SCALE[config.encoding], dtype=self.dtype),
                             persistent=False)

    def features(self, u: Any) -> torch.Tensor:
        u = self._pushes(u)
        return torch.cat([push_mod.encode(u, self.config.encoding), self.physics(u) / self._phys_scale], -1)

    def base(self, u: Any) -> torch.Tensor:
        return self.physics(self._pushes(u))


class PhysicsModel(PushModel):
    """The analytical model alone: nothing to train. It has no parameters, so it has no NTK;
    `components.learning.uncertainty` refuses it with a clear error rather than pretend to know."""

    kind = "physics"

    def forward(self, u: Any) -> torch.Tensor:
        return self.physics(self._pushes(u))


def build_model(kind: str, size_xy: Any, config: ModelConfig | None = None, seed: int = 0) -> PushModel:
    """A freshly initialized model of `kind` for an object of extents `size_xy`; the weights
    depend only on `seed` (the global torch RNG is left untouched)."""
    if kind not in MODEL_KINDS:
        raise ConfigError(f"unknown model kind {kind!r}; known kinds: {', '.join(MODEL_KINDS)}")
    config = config or ModelConfig()
    if len(size_xy) != 2 or not all(float(s) > 0 and math.isfinite(float(s)) for s in size_xy):
        raise ConfigError(f"size_xy must be two positive extents in metres, got {size_xy!r}")
    cls = {"mlp": MLPModel, "residual": ResidualModel, "physics": PhysicsModel}[kind]
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return cls(size_xy, config)


# ---------------------------------------------------------------------------------------------
# data checks


def check_pushes(u: Any, name: str = "pushes") -> np.ndarray:
    """Canonical pushes as float64 (N, 3), or a clear InvalidPushError naming the first bad one."""
    try:
        return push_mod.validate(u)
    except push_mod.InvalidPushError as e:
        raise push_mod.InvalidPushError(f"{name}: {e}") from None


def check_effects(y: Any, n: int, name: str = "effects") -> np.ndarray:
    """Effects ΔT as float64 (n, 3): right shape, all finite."""
    arr = np.asarray(y.detach().cpu().numpy() if isinstance(y, torch.Tensor) else y, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3) as (dx, dy, dtheta), got {arr.shape}")
    if len(arr) != n:
        raise ValueError(f"{name}: {len(arr)} rows for {n} pushes")
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        raise ValueError(f"{name}: row {int(np.flatnonzero(bad)[0])} contains NaN or infinity")
    return arr


# ---------------------------------------------------------------------------------------------
# training


class FitHistory(TypedDict):
    """What a fit reports: per-epoch mean training loss, the final learning rate, its seconds
    (for `fit_seeds`, the whole group's), its epochs and the engine that ran it (fused,
    fused-seeds, autograd, or none: nothing to train)."""

    loss: list[float]
    lr: float
    seconds: float
    epochs: int
    engine: str
    seeds_fitted_together: NotRequired[int]  # `fit_seeds` only: how many were fitted as one network


def fit(model: nn.Module, u: Any, y: Any, config: TrainingConfig | None = None, seed: int = 0,
        engine: Literal["auto", "fused", "autograd"] = "auto") -> FitHistory:
    """Train `model` in place on pushes u (N, 3) and effects y (N, 3); returns its history.

    Adam on the SE(2) loss, mini-batches drawn by a seeded permutation each epoch, and
    ReduceLROnPlateau on the epoch's training loss: deterministic given the seed.

    Fast on a CPU because nothing that does not depend on the parameters is recomputed:
    features and the physics base are computed once, minibatches are index tensors into them
    (no DataLoader, no collation), and for our Linear/LeakyReLU networks the 'fused' engine
    replaces autograd and torch.optim with a hand-written backward pass and one Adam update on
    a single flat parameter vector (the per-step cost of a 10k-parameter net is Python and
    dispatch overhead, not arithmetic). 'autograd' is the same algorithm through torch's
    autograd and Adam, for any module; both give the same result up to float rounding.
    """
    config = config or TrainingConfig()
    u64 = check_pushes(u)
    y64 = check_effects(y, len(u64))
    t0 = time.perf_counter()
    params = [p for p in model.parameters() if p.requires_grad]
    if not params or len(u64) == 0:
        return {"loss": [], "lr": config.lr, "seconds": 0.0, "epochs": 0, "engine": "none"}
    dtype, device = params[0].dtype, params[0].device
    ut = torch.as_tensor(u64, dtype=dtype, device=device)
    yt = torch.as_tensor(y64, dtype=dtype, device=device)
    if isinstance(model, PushModel):
        with torch.no_grad():
            x, b = model.features(ut), model.base(ut)
    else:
        x, b = ut, None
    fusable = has_fused_engine(model)
    if engine == "fused" and not fusable:
        raise ValueError("the fused engine needs a push model whose net is Linear/LeakyReLU layers")
    use_fused = fusable and engine in ("auto", "fused")
    model.train()
    with torch_threads(1):  # one thread for the fit (see `torch_threads`)
        if use_fused:
            assert isinstance(model, PushModel) and b is not None  # fusable
            losses, lr = _fit_fused(model, x, b, yt, config, int(seed))
        else:
            losses, lr = _fit_autograd(model, x, b, yt, config, int(seed))
    model.eval()
    return {"loss": losses, "lr": lr, "seconds": time.perf_counter() - t0, "epochs": config.epochs,
            "engine": "fused" if use_fused else "autograd"}


class _Plateau:
    """ReduceLROnPlateau(mode='min', threshold=1e-4 relative), as torch defines it."""

    def __init__(self, lr: float, patience: int, factor: float) -> None:
        self.lr, self.patience, self.factor = lr, patience, factor
        self.best, self.bad = math.inf, 0

    def step(self, loss: float) -> float:
        if loss < self.best * (1 - 1e-4):
            self.best, self.bad = loss, 0
        else:
            self.bad += 1
        if self.bad > self.patience:
            new = self.lr * self.factor
            if self.lr - new > 1e-8:
                self.lr = new
            self.bad = 0
        return self.lr


def _fit_autograd(model: nn.Module, x: torch.Tensor, b: torch.Tensor | None, yt: torch.Tensor,
                  config: TrainingConfig, seed: int) -> tuple[list[float], float]:
    params = [p for p in model.parameters() if p.requires_grad]
    gen = torch.Generator().manual_seed(seed)
    opt = torch.optim.Adam(params, lr=config.lr, weight_decay=config.weight_decay)
    plateau = _Plateau(config.lr, config.plateau_patience, config.plateau_factor)
    n, bs = len(x), min(config.batch_size, len(x))
    losses: list[float] = []
    for _ in range(config.epochs):
        perm = torch.randperm(n, generator=gen)
        total = torch.zeros((), dtype=yt.dtype)
        for start in range(0, n, bs):
            idx = perm[start : start + bs]
            pred = cast(PushModel, model).head(x[idx], b[idx]) if b is not None else model(x[idx])  # b: a push model
            loss = se2_error(pred, yt[idx], config.w_o).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += loss.detach() * len(idx)
        losses.append(float(total) / n)
        lr = plateau.step(losses[-1])
        for g in opt.param_groups:
            g["lr"] = lr
    return losses, plateau.lr


def has_fused_engine(model: nn.Module) -> bool:
    """Whether `fit` trains `model` with its fused engine, and so `fit_seeds` can batch it: a
    push model whose net is Linear/LeakyReLU layers (not the parameter-free physics model)."""
    net = getattr(model, "net", None)
    return isinstance(model, PushModel) and net is not None and mlp_layers(net) is not None


def mlp_layers(net: nn.Module) -> list[tuple[nn.Linear, float | None]] | None:
    """[(linear, slope of the activation after it or None)] if `net` is Linear/LeakyReLU/ReLU
    layers ending in a Linear, else None. The structure the fused trainer and fast NTK need."""
    if not isinstance(net, nn.Sequential) or len(net) == 0:
        return None
    out: list[tuple[nn.Linear, float | None]] = []
    for m in net:
        if isinstance(m, nn.Linear):
            out.append((m, None))
        elif isinstance(m, (nn.LeakyReLU, nn.ReLU)) and out and out[-1][1] is None:
            out[-1] = (out[-1][0], float(getattr(m, "negative_slope", 0.0)))
        else:
            return None
    return out if out[-1][1] is None else None


_TWO_PI = 2 * math.pi


def _layer_shapes(layers: list[tuple[nn.Linear, float | None]]) -> tuple[list[tuple[int, int]], list[int]]:
    """Each layer's [W | b] block shape (out, in + 1) and size in the fused trainers' flat vector."""
    shapes = [(lin.out_features, lin.in_features + 1) for lin, _ in layers]
    return shapes, [o * i for o, i in shapes]


def _flat_weights(layers: list[tuple[nn.Linear, float | None]]) -> torch.Tensor:
    """A net's parameters as the fused trainers hold them: one vector, each layer's [W | b] in turn."""
    return torch.cat([torch.cat([lin.weight.detach(), lin.bias.detach()[:, None]], 1).reshape(-1) for lin, _ in layers])


def _copy_back(layers: list[tuple[nn.Linear, float | None]], blocks: list[torch.Tensor]) -> None:
    """The trained [W | b] blocks written back into the net's layers."""
    for (lin, _), wa in zip(layers, blocks):
        lin.weight.copy_(wa[:, :-1])
        lin.bias.copy_(wa[:, -1])


def _adam(params: list[torch.Tensor], grads: list[torch.Tensor], m1: list[torch.Tensor], m2: list[torch.Tensor],
          steps: list[torch.Tensor], lr: float) -> None:
    """One step of torch.optim's own fused Adam (its defaults; weight decay is added to the
    gradient beforehand, as `torch.optim.Adam` does) on flat vectors."""
    torch._fused_adam_(params, grads, m1, m2, [], steps, lr=lr, beta1=0.9, beta2=0.999,
                       weight_decay=0.0, eps=1e-8, amsgrad=False, maximize=False)


def _se2_loss_grad(buf: dict[str, Any], tb: torch.Tensor, rb: torch.Tensor, thb: torch.Tensor, w_o: float) -> None:
    """The SE(2) loss ‖Δp‖ + w_o |wrap Δθ| of a minibatch, per sample, into rb and thb, and k ×
    its gradient w.r.t. the prediction into buf["g"]: the last layer's pre-activation becomes
    prediction − target in place (the fused trainers' buffers, `_step_buffers`)."""
    buf["pre"][-1].sub_(tb)
    torch.hypot(buf["d0"], buf["d1"], out=rb)
    torch.add(buf["d2"], math.pi, out=thb).remainder_(_TWO_PI).sub_(math.pi)  # wrapped Δθ
    torch.nn.functional.normalize(buf["d01"], dim=-1, eps=1e-30, out=buf["g01"])  # Δp/‖Δp‖, 0 at 0
    torch.sign(thb, out=buf["g2"]).mul_(w_o)


def _step_buffers(layers: list[tuple[nn.Linear, float | None]], k: int, dtype: torch.dtype,
                  dev: torch.device) -> dict[str, Any]:
    """`_fit_fused`'s buffers for a minibatch of k (the last of an epoch may be smaller):
    activations with their ones column, pre-activations, the loss gradient, and fixed views."""
    hidden = [torch.ones(k, lin.in_features + 1, dtype=dtype, device=dev) for lin, _ in layers[1:]]
    pre = [torch.empty(k, lin.out_features, dtype=dtype, device=dev) for lin, _ in layers]
    g = torch.empty(k, 3, dtype=dtype, device=dev)
    out = pre[-1]
    return {"hidden": hidden, "hidden_out": [h[:, :-1] for h in hidden], "pre": pre, "g": g,
            "d0": out[:, 0], "d1": out[:, 1], "d2": out[:, 2], "d01": out[:, :2], "g01": g[:, :2], "g2": g[:, 2]}


def _fit_fused(model: PushModel, x: torch.Tensor, b: torch.Tensor, yt: torch.Tensor,
               config: TrainingConfig, seed: int) -> tuple[list[float], float]:
    """The autograd loop's algorithm with every per-step cost that is not arithmetic removed.

    A step of a 10k-parameter net on 20 samples is ~40 tiny kernels, so the time is dispatch
    overhead per kernel; this loop issues as few as possible and allocates nothing:
      * each layer's weight and bias are one block [W | b] of one flat parameter vector, and each
        layer's input carries a ones column, so the forward pre-activation and the backward
        weight-and-bias gradient are one `mm` each, written into preallocated buffers / the flat
        gradient (`out=`);
      * the LeakyReLU derivative is applied by `leaky_relu_backward` from the kept
        pre-activation (no masks);
      * the physics base is folded into the targets once (pred − y = net − (y − base)), the data
        (with their ones column) are permuted and split once per epoch (views per step, no
        gathers or copies), every buffer and view a step touches is made once, the mean's 1/k is
        the `alpha` of the weight-gradient GEMMs, and the per-sample losses are written into an
        epoch buffer and summed once per epoch;
      * Adam is one fused kernel (`torch._fused_adam_`, torch.optim's own fused Adam) on the flat
        vectors.
    Same minibatches (the seeded permutation), same loss and gradient, same Adam and schedule as
    `_fit_autograd`: tested equal to float rounding.
    """
    layers = mlp_layers(model.net)
    assert layers is not None
    dtype, dev = x.dtype, x.device
    shapes, sizes = _layer_shapes(layers)
    flat = _flat_weights(layers).to(dtype)
    grad = torch.zeros_like(flat)
    Wa = [v.view(sh) for v, sh in zip(torch.split(flat, sizes), shapes)]  # [W | b] per layer
    gWa = [v.view(sh) for v, sh in zip(torch.split(grad, sizes), shapes)]
    W = [w[:, :-1] for w in Wa]  # views: the weights without the bias column
    slopes = [s for _, s in layers]
    m1, m2 = torch.zeros_like(flat), torch.zeros_like(flat)
    step_t = torch.zeros((), dtype=torch.float32, device=dev)
    wd, w_o = config.weight_decay, config.w_o
    gen = torch.Generator().manual_seed(seed)
    plateau = _Plateau(config.lr, config.plateau_patience, config.plateau_factor)
    n, bs = len(x), min(config.batch_size, len(x))
    target = yt - b  # pred − y = net(x) − (y − base)
    x_aug = torch.cat([x, torch.ones(n, 1, dtype=dtype, device=dev)], 1)  # the first layer's [h; 1]
    bufs = {k: _step_buffers(layers, k, dtype, dev) for k in {bs, n % bs or bs}}
    r_all = torch.empty(n, dtype=dtype, device=dev)
    th_all = torch.empty(n, dtype=dtype, device=dev)
    losses: list[float] = []
    last = len(layers) - 1
    with torch.no_grad():
        for _ in range(config.epochs):
            perm = torch.randperm(n, generator=gen).to(dev)
            xs, ts = x_aug[perm].split(bs), target[perm].split(bs)
            rs, ths = r_all.split(bs), th_all.split(bs)
            lr = plateau.lr
            for xb, tb, rb, thb in zip(xs, ts, rs, ths):
                buf = bufs[len(xb)]
                pre, hidden_out, g = buf["pre"], buf["hidden_out"], buf["g"]
                acts = [xb, *buf["hidden"]]
                for i, s in enumerate(slopes):
                    torch.mm(acts[i], Wa[i].t(), out=pre[i])
                    if s is not None:
                        torch._C._nn.leaky_relu(pre[i], s, out=hidden_out[i])
                _se2_loss_grad(buf, tb, rb, thb, w_o)  # k × the gradient w.r.t. the prediction, in g
                gi, k = g, len(xb)
                for i in range(last, -1, -1):  # the mean's 1/k enters as alpha of each weight gradient
                    torch.addmm(gWa[i], gi.t(), acts[i], beta=0, alpha=1.0 / k, out=gWa[i])
                    if i > 0:
                        gi = torch.ops.aten.leaky_relu_backward(gi @ W[i], pre[i - 1], slopes[i - 1], False)
                if wd:
                    grad.add_(flat, alpha=wd)
                step_t += 1
                _adam([flat], [grad], [m1], [m2], [step_t], lr)
            losses.append(float(r_all.sum() + w_o * th_all.abs().sum()) / n)
            plateau.step(losses[-1])
        _copy_back(layers, Wa)
    return losses, plateau.lr


def fit_seeds(models: list[PushModel], data: list[tuple[Any, Any]], seeds: list[int],
              config: TrainingConfig | None = None) -> list[FitHistory]:
    """Train several models of one architecture at once, each on its own data with its own seed,
    as one batched network: model s ends as `fit(models[s], *data[s], config, seeds[s])` would
    leave it, bit for bit on this machine's CPU (tested), and gets the same history.

    For the learning cells of one (object, model, strategy) that stand at the same round: their
    networks have one shape and their training sets one size, so every step of all of them is one
    batched GEMM per layer and direction (`bmm`) instead of one small GEMM per seed. A step of a
    10k-parameter net on 20 samples is dispatch overhead, not arithmetic (`_fit_fused`), so S
    seeds cost about one step's overhead instead of S. Each seed keeps its own minibatch order
    (its own seeded permutation), its own initial weights, its own plateau schedule (Adam runs
    once per group of seeds at the same learning rate, on their own moments) and its own loss.
    Needs `fit`'s fused engine (push models of Linear/LeakyReLU layers) and equal training-set
    sizes; a ValueError otherwise, before any training.
    """
    config = config or TrainingConfig()
    if not (len(models) == len(data) == len(seeds)) or not models:
        raise ValueError(f"fit_seeds needs one data set and one seed per model, got {len(models)} models, "
                         f"{len(data)} data sets, {len(seeds)} seeds")
    if not all(has_fused_engine(m) for m in models):
        raise ValueError("fit_seeds needs push models whose nets are Linear/LeakyReLU layers (fit's fused engine)")
    lists = cast(list[list[tuple[nn.Linear, float | None]]], [mlp_layers(m.net) for m in models])
    shape = [(lin.out_features, lin.in_features, slope) for lin, slope in lists[0]]
    if any([(lin.out_features, lin.in_features, slope) for lin, slope in ls] != shape for ls in lists):
        raise ValueError("fit_seeds needs models of one architecture (the same layers and activations)")
    checked = []
    for u, y in data:
        u64 = check_pushes(u)
        checked.append((u64, check_effects(y, len(u64))))
    sizes = {len(u64) for u64, _ in checked}
    if len(sizes) != 1 or 0 in sizes:
        raise ValueError(f"fit_seeds needs non-empty training sets of one size, got sizes {sorted(sizes)}")
    params = [p for p in models[0].parameters() if p.requires_grad]
    dtype, dev = params[0].dtype, params[0].device
    if any(p.dtype != dtype or p.device != dev for m in models for p in m.parameters()):
        raise ValueError("fit_seeds needs models of one dtype on one device")
    t0 = time.perf_counter()
    xs, targets = [], []
    with torch.no_grad():
        for m, (u64, y64) in zip(models, checked):
            ut = torch.as_tensor(u64, dtype=dtype, device=dev)
            xs.append(m.features(ut))
            targets.append(torch.as_tensor(y64, dtype=dtype, device=dev) - m.base(ut))  # pred − y = net − (y − base)
    for m in models:
        m.train()
    with torch_threads(1):
        losses, lrs = _fit_fused_seeds(lists, torch.stack(xs), torch.stack(targets), config, [int(s) for s in seeds])
    for m in models:
        m.eval()
    seconds = time.perf_counter() - t0
    return [{"loss": loss, "lr": lr, "seconds": seconds, "epochs": config.epochs, "engine": "fused-seeds",
             "seeds_fitted_together": len(models)} for loss, lr in zip(losses, lrs)]


class _SeedNets:
    """S networks of one architecture as one set of buffers, for `_fit_fused_seeds`: each seed's
    parameters one flat row laid out as `_fit_fused`'s vector (each layer's [W | b] of all seeds
    a strided (S, out, in + 1) view), and every seed's block of every buffer 64-byte aligned as a
    tensor of its own is (`per_seed`): MKL's GEMMs round some small shapes differently at other
    alignments, and each seed must round as its own fit does."""

    def __init__(self, layer_lists: list[list[tuple[nn.Linear, float | None]]], dtype: torch.dtype,
                 dev: torch.device) -> None:
        self.n_seeds, self.dtype, self.dev = len(layer_lists), dtype, dev
        self.layers = layer_lists[0]
        self.last = len(self.layers) - 1
        self.slopes = [s for _, s in self.layers]
        shapes, sizes = _layer_shapes(self.layers)
        self.flat, self.grad, self.m1, self.m2 = (self.per_seed(sum(sizes)) for _ in range(4))
        for row, ls in zip(self.flat, layer_lists):
            row.copy_(_flat_weights(ls))
        self.Wa = [v.view(self.n_seeds, *sh) for v, sh in zip(torch.split(self.flat, sizes, dim=1), shapes)]
        self.gWa = [v.view(self.n_seeds, *sh) for v, sh in zip(torch.split(self.grad, sizes, dim=1), shapes)]
        self.W = [w[:, :, :-1] for w in self.Wa]
        self.bufs: dict[int, dict[str, Any]] = {}

    def per_seed(self, *tail: int) -> torch.Tensor:
        """An (S, *tail) buffer whose seed blocks each start 64-byte aligned, as a tensor of its
        own does."""
        m = math.prod(tail)
        return torch.zeros(self.n_seeds, -(-m // 16) * 16, dtype=self.dtype, device=self.dev)[:, :m].view(self.n_seeds, *tail)

    def buffers(self, k: int) -> dict[str, Any]:
        """`_step_buffers` with a leading seed dimension, and the backward pass's own: gi @ W[i]
        (`back`) and the gradient w.r.t. each layer's output (`gout`; the loss gradient g for the
        last), so that each layer's weight gradient runs per seed, as baddbmm does inside, on views
        made once instead of the slices it makes each call."""
        layers, last = self.layers, self.last
        hidden = [self.per_seed(k, lin.in_features + 1).fill_(1.0) for lin, _ in layers[1:]]
        pre = [self.per_seed(k, lin.out_features) for lin, _ in layers]
        g = self.per_seed(k, 3)
        out = pre[-1]
        back = {i: self.per_seed(k, layers[i][0].in_features) for i in range(1, last + 1)}
        gout = {**{i: self.per_seed(k, layers[i][0].out_features) for i in range(last)}, last: g}
        return {"hidden": hidden, "hidden_out": [h[:, :, :-1] for h in hidden], "pre": pre, "g": g,
                "d0": out[:, :, 0], "d1": out[:, :, 1], "d2": out[:, :, 2], "d01": out[:, :, :2],
                "g01": g[:, :, :2], "g2": g[:, :, 2], "back": back, "gout": gout}

    def views(self, xb: torch.Tensor) -> list[list[tuple[Any, ...]]]:
        """For each layer, each seed's operands of a minibatch, made once (a view costs as much
        Python time as the tiny GEMM it feeds): input, weights transposed, pre-activation, weight
        gradient, output gradient transposed, output gradient, weights without bias, gi @ W."""
        buf = self.bufs[xb.shape[1]]
        acts, gout, back, Wa, gWa, W = [xb, *buf["hidden"]], buf["gout"], buf["back"], self.Wa, self.gWa, self.W
        return [[(acts[i][s], Wa[i][s].t(), buf["pre"][i][s], gWa[i][s], gout[i][s].t(), gout[i][s], W[i][s],
                  back[i][s] if i > 0 else None) for s in range(self.n_seeds)] for i in range(self.last + 1)]

    def batched_where_equal(self, xb: torch.Tensor, views: list[list[tuple[Any, ...]]]) -> list[tuple[bool, bool]]:
        """Per layer, whether its forward GEMM and its gi @ W may run as one bmm for all seeds:
        where this machine's bmm rounds exactly as the per-seed GEMMs do, on these very buffers.
        The kernel a GEMM takes depends on shapes, strides and alignment, never on the values,
        so one probe with random inputs decides it (MKL's batched kernels round some small
        shapes, e.g. minibatches of 1 and 4 here, otherwise). The buffers probed are overwritten
        before they are read in training (the hidden ones' ones column is restored)."""
        buf = self.bufs[xb.shape[1]]
        probe = torch.Generator(device=self.dev).manual_seed(0)
        acts, out = [xb, *buf["hidden"]], []
        for i in range(self.last + 1):
            for t in (acts[i], buf["gout"][i]):
                t.copy_(torch.rand(t.shape, generator=probe, dtype=self.dtype, device=self.dev))
            fwd_ref, bwd_ref = [], []  # each seed's products as its own GEMMs make them
            for a_s, w_t, out_s, _, _, g_s, w_s, back_s in views[i]:
                fwd_ref.append(torch.mm(a_s, w_t, out=out_s).clone())
                if i > 0:
                    bwd_ref.append(torch.mm(g_s, w_s, out=back_s).clone())
            torch.bmm(acts[i], self.Wa[i].transpose(1, 2), out=buf["pre"][i])
            fwd = all(torch.equal(got, ref) for got, ref in zip(buf["pre"][i], fwd_ref))
            bwd = False
            if i > 0:
                torch.bmm(buf["gout"][i], self.W[i], out=buf["back"][i])
                bwd = all(torch.equal(got, ref) for got, ref in zip(buf["back"][i], bwd_ref))
            out.append((fwd, bwd))
        for h in buf["hidden"]:
            h.fill_(1.0)
        xb.zero_()
        return out

    def forward_backward(self, batch: tuple[Any, ...], w_o: float) -> None:
        """One minibatch's forward pass, loss and backward pass into the gradient rows, every
        seed's products as its own fit makes them: one bmm where `batched_where_equal` found it
        the same, else one GEMM per seed; every weight gradient one addmm per seed."""
        xb, tb, rb, thb, views, batched = batch
        k, last = xb.shape[1], self.last
        buf = self.bufs[k]
        pre, hidden_out = buf["pre"], buf["hidden_out"]
        acts = [xb, *buf["hidden"]]
        for i, sl in enumerate(self.slopes):
            if batched[i][0]:
                torch.bmm(acts[i], self.Wa[i].transpose(1, 2), out=pre[i])
            else:
                for a_s, w_t, out_s, *_ in views[i]:  # each seed's GEMM, as its own fit makes it
                    torch.mm(a_s, w_t, out=out_s)
            if sl is not None:
                torch._C._nn.leaky_relu(pre[i], sl, out=hidden_out[i])
        _se2_loss_grad(buf, tb, rb, thb, w_o)
        for i in range(last, -1, -1):  # buf["gout"][last] is g, the loss gradient
            for a_s, _, _, gw_s, g_t, g_s, w_s, back_s in views[i]:
                torch.addmm(gw_s, g_t, a_s, beta=0, alpha=1.0 / k, out=gw_s)
                if i > 0 and not batched[i][1]:
                    torch.mm(g_s, w_s, out=back_s)
            if i > 0:
                if batched[i][1]:
                    torch.bmm(buf["gout"][i], self.W[i], out=buf["back"][i])
                torch.ops.aten.leaky_relu_backward.grad_input(buf["back"][i], pre[i - 1], self.slopes[i - 1],
                                                              False, grad_input=buf["gout"][i - 1])


def _fit_fused_seeds(layer_lists: list[list[tuple[nn.Linear, float | None]]], x: torch.Tensor, target: torch.Tensor,
                     config: TrainingConfig, seeds: list[int]) -> tuple[list[list[float]], list[float]]:
    """`_fit_fused` for S networks at once: x (S, n, d) features, target (S, n, 3) = y − base.
    The same operations as `_fit_fused` with a leading seed dimension, on the seeds' flat rows
    (`_SeedNets`), so Adam runs on the same vectors. A layer's forward GEMM and its backward
    product gi @ W are one bmm for all seeds where a probe on the very buffers shows bmm
    rounding as the per-seed GEMMs do (`_SeedNets.batched_where_equal`; here all but the
    3-wide output layer and minibatches of 1 and 4), else one GEMM per seed. Every weight
    gradient runs as one addmm per seed: baddbmm is that same loop inside, on slices it makes
    each call (most of its time), so the views are made once instead. So each seed's arithmetic
    is its single fit's, bit for bit, on any machine (tested). Loss sums and the plateau schedule
    are per seed, in the same order as `_fit_fused`."""
    n_seeds, n = x.shape[0], x.shape[1]
    dtype, dev = x.dtype, x.device
    nets = _SeedNets(layer_lists, dtype, dev)
    flat, grad, m1, m2 = nets.flat, nets.grad, nets.m1, nets.m2
    step_t = torch.zeros((), dtype=torch.float32, device=dev)
    wd, w_o = config.weight_decay, config.w_o
    gens = [torch.Generator().manual_seed(s) for s in seeds]
    plateaus = [_Plateau(config.lr, config.plateau_patience, config.plateau_factor) for _ in seeds]
    bs = min(config.batch_size, n)
    x_aug = torch.cat([x, torch.ones(n_seeds, n, 1, dtype=dtype, device=dev)], 2)
    xs_buf, ts_buf = nets.per_seed(*x_aug.shape[1:]), nets.per_seed(*target.shape[1:])
    nets.bufs = {k: nets.buffers(k) for k in {bs, n % bs or bs}}
    r_all, th_all = nets.per_seed(n), nets.per_seed(n)
    losses: list[list[float]] = [[] for _ in seeds]
    # the minibatches: fixed views into the seeds' permuted copies, remade in place each epoch
    batches = []
    for xb, tb, rb, thb in zip(xs_buf.split(bs, dim=1), ts_buf.split(bs, dim=1), r_all.split(bs, dim=1),
                               th_all.split(bs, dim=1)):
        views = nets.views(xb)
        batches.append((xb, tb, rb, thb, views, nets.batched_where_equal(xb, views)))
    with torch.no_grad():
        for _ in range(config.epochs):
            for s, gen in enumerate(gens):  # each seed's own minibatch order
                perm = torch.randperm(n, generator=gen).to(dev)
                torch.index_select(x_aug[s], 0, perm, out=xs_buf[s])
                torch.index_select(target[s], 0, perm, out=ts_buf[s])
            # Adam once per group of seeds at one learning rate (all of them until schedules part)
            groups: dict[float, list[int]] = {}
            for s, pl in enumerate(plateaus):
                groups.setdefault(pl.lr, []).append(s)
            adam = [(lr, [flat[s] for s in ms], [grad[s] for s in ms], [m1[s] for s in ms], [m2[s] for s in ms],
                     [step_t] * len(ms)) for lr, ms in groups.items()]  # per seed's flat vector, as `_fit_fused`
            for batch in batches:
                nets.forward_backward(batch, w_o)
                if wd:
                    grad.add_(flat, alpha=wd)
                step_t += 1
                for lr, ps, gs, m1s, m2s, steps in adam:  # same rounding as `_fit_fused`
                    _adam(ps, gs, m1s, m2s, steps, lr)
            for s, pl in enumerate(plateaus):
                losses[s].append(float(r_all[s].sum() + w_o * th_all[s].abs().sum()) / n)
                pl.step(losses[s][-1])
        for s, ls in enumerate(layer_lists):
            _copy_back(ls, [wa[s] for wa in nets.Wa])
    return losses, [pl.lr for pl in plateaus]


@torch.no_grad()
def predict(model: nn.Module, u: Any, batch: int = 65536) -> torch.Tensor:
    """ΔT (N, 3) for canonical pushes u, without gradients, in batches (any N)."""
    ut = u if isinstance(u, torch.Tensor) else torch.as_tensor(np.asarray(u, dtype=np.float64))
    if ut.ndim != 2 or ut.shape[-1] != 3:
        raise ValueError(f"pushes must have shape (N, 3) as (side, offset, distance), got {tuple(ut.shape)}")
    was_training = model.training
    model.eval()
    out = [model(ut[i : i + batch]) for i in range(0, len(ut), batch)] or [torch.zeros(0, 3)]
    model.train(was_training)
    return torch.cat(out)


def errors(pred: Any, obs: Any, w_o: float = W_ORIENTATION) -> dict[str, float]:
    """Mean SE(2), position (m) and rotation (rad) errors, the paper's reported figures."""
    p = torch.tensor(np.asarray(pred, dtype=np.float64)) if not isinstance(pred, torch.Tensor) else pred.double()
    o = torch.tensor(np.asarray(obs, dtype=np.float64)) if not isinstance(obs, torch.Tensor) else obs.double()
    return {
        "se2": float(se2_error(p, o, w_o).mean()),
        "position": float(position_error(p, o).mean()),
        "rotation": float(rotation_error(p, o).mean()),
    }


# ---------------------------------------------------------------------------------------------
# checkpoints


def checkpoint_payload(model: PushModel, meta: dict[str, Any] | None = None) -> dict[str, Any]:
    """What a checkpoint holds: the state dict plus everything needed to rebuild the model.
    Only tensors, plain containers, strings and numbers, so `weights_only=True` loads it."""
    meta = dict(meta or {})
    meta.setdefault("kind", model.kind)
    meta.setdefault("size_xy", list(model.size_xy))
    meta.setdefault("model_config", model.config.model_dump(mode="json"))
    if "object" not in meta:
        raise ValueError("checkpoint meta must name the object ('object': name), the planner checks it")
    if meta["kind"] != model.kind:
        raise ValueError(f"meta kind {meta['kind']!r} does not match the model's kind {model.kind!r}")
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    return {"format": "activepusher-model-1", "meta": meta, "state_dict": state}


def save_checkpoint(path: str | Path, model: PushModel, meta: dict[str, Any]) -> Path:
    """Write a checkpoint (state dict + meta with object, kind, size_xy, model_config)."""
    return write_payload(path, checkpoint_payload(model, meta))


def write_payload(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write a payload from `checkpoint_payload` atomically (a reader never sees half a file)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_suffix(p.suffix + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(p)
    return p


def payload_bytes(payload: dict[str, Any]) -> bytes:
    """A payload from `checkpoint_payload` as the bytes of its file (how a round's checkpoint
    travels from a learner to the driver, and is stored by it)."""
    buf = io.BytesIO()
    torch.save(payload, buf)
    return buf.getvalue()


def payload_from_bytes(blob: bytes) -> dict[str, Any]:
    """`payload_bytes` read back, with weights_only=True (tensors and plain values, nothing else)."""
    return cast(dict[str, Any], torch.load(io.BytesIO(blob), weights_only=True, map_location="cpu"))


def model_from_payload(payload: dict[str, Any]) -> tuple[PushModel, dict[str, Any]]:
    """Rebuild a model from a checkpoint payload (loaded or in memory)."""
    if not isinstance(payload, dict) or payload.get("format") != "activepusher-model-1":
        raise ConfigError("not an activepusher model checkpoint")
    meta = payload["meta"]
    # checkpoints written before the encoding was configurable used the one-hot encoding
    model_config = {"encoding": "onehot", **meta["model_config"]}
    model = build_model(meta["kind"], meta["size_xy"], ModelConfig.model_validate(model_config))
    model.load_state_dict(payload["state_dict"])
    model.eval()
    return model, meta


_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")  # terminal colour codes some libraries put in their messages


def load_checkpoint(path: str | Path) -> tuple[PushModel, dict[str, Any]]:
    """(model in eval mode, meta) from a checkpoint file, loaded with weights_only=True."""
    try:
        p = require_file(path, "checkpoint")
    except PathError as e:
        raise ConfigError(str(e)) from None
    try:
        return model_from_payload(torch.load(p, weights_only=True, map_location="cpu"))
    except Exception as e:  # noqa: BLE001 - junk, truncated or foreign files all get one clear line
        why = _ANSI.sub("", str(e)).strip()
        if why.startswith("Weights only load failed"):  # torch then advises weights_only=False: unsafe here
            why = "it holds objects other than tensors and plain values, which are never loaded, for safety"
        why = why.splitlines()[0][:200] if why else ""
        raise ConfigError(f"{p} is not an activepusher model checkpoint ({type(e).__name__}"
                          f"{': ' + why if why else ''})") from None
