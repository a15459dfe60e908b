"""The learner's speed code, apart from its mathematics, each next to a plain reference it equals.

CPU kernels for the shapes of MADDPG-family updates (groups of small MLPs, 5- or 10-way softmaxes),
written for speed; :mod:`macph.learner.networks` and :mod:`macph.learner.losses` state the mathematics
and call these. Each fast path has a plain reference implementation here (``*_reference``), and
``tests/learner/test_kernels.py`` checks that they agree (bit for bit where the arithmetic is the same,
within float32 rounding where the order of operations differs) in values and gradients.

- :func:`softmax_last`: a hand-written softmax over a tiny last axis (several times faster than
  ``torch.softmax`` there), with ``torch.softmax`` below :data:`SMALL` elements (acting);
- :func:`bias_act`: ``act(z + b)`` in place, ReLU through torch's fused ``_add_relu_`` (with its own
  autograd function);
- :func:`mlp_forward_fast`: batched MLP forward with the fused bias+activation, ``baddbmm`` for a few rows,
  and row chunks without autograd; :func:`mlp_forward_mixed`: bfloat16 matmul inputs with float32
  accumulation; :func:`mlp_forward_layer_norm`: the LayerNorm variant (plain code, no fast path).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

import torch
from torch import Tensor

__all__ = [
    "ACTIVATIONS",
    "SMALL",
    "CHUNK_ROWS",
    "softmax_last",
    "softmax_last_reference",
    "bias_act",
    "mlp_forward_fast",
    "mlp_forward_mixed",
    "mlp_forward_layer_norm",
    "mlp_forward_plain",
    "mlp_forward_reference",
]

SMALL = 4096  # elements below which one torch.softmax call beats the hand-written kernel sequence


def softmax_last(x: Tensor, scale: Tensor | None = None) -> Tensor:
    """``softmax(x)`` over the last axis, optionally of ``x − log(scale)`` (i.e. ``∝ exp(x) / scale``).

    Hand-written because ``torch.softmax`` over a tiny last axis (5 or 10 actions) is several times
    slower on CPU than these few vectorised ops. The max is detached: softmax is shift invariant, so
    its gradient through the max is exactly zero and need not be computed. In-place ops are used only
    when no gradient is needed. Small inputs (acting: a few rows) use ``torch.softmax``, one kernel
    launch, since there per-op overhead, not arithmetic, is the cost.
    """
    if x.numel() <= SMALL:
        return torch.softmax(x if scale is None else x - torch.log(scale), dim=-1)
    m = x.detach().amax(dim=-1, keepdim=True)
    if x.requires_grad:
        e = torch.exp(x - m)
        if scale is not None:
            e = e / scale
        return e / e.sum(dim=-1, keepdim=True)
    e = torch.sub(x, m).exp_()
    if scale is not None:
        e.div_(scale)
    return e.div_(e.sum(dim=-1, keepdim=True))


def softmax_last_reference(x: Tensor, scale: Tensor | None = None) -> Tensor:
    """What :func:`softmax_last` computes, plainly: ``torch.softmax(x − log(scale))`` over the last axis."""
    return torch.softmax(x if scale is None else x - torch.log(scale), dim=-1)


ACTIVATIONS = {"relu": torch.relu_, "tanh": torch.tanh_}
"""In-place hidden nonlinearities (autograd-safe: ReLU's and tanh's backward need only their result)."""


class _AddReLU(torch.autograd.Function):
    """``relu(z + b)`` in one pass over ``z``, in place (torch's fused CPU kernel ``_add_relu_``).

    The same arithmetic as ``z.add_(b).relu_()`` (bit for bit) at half the memory traffic; the backward is
    autograd's own for those two ops: ``threshold_backward`` on the result, and its sum to ``b``'s shape.
    """

    @staticmethod
    def forward(ctx, z: Tensor, b: Tensor) -> Tensor:  # noqa: ANN001 - autograd signature
        out = torch.ops.aten._add_relu_(z, b)
        ctx.mark_dirty(z)
        ctx.save_for_backward(out)
        ctx.b_shape = b.shape
        return out

    @staticmethod
    def backward(ctx, g: Tensor) -> tuple[Tensor | None, Tensor | None]:  # noqa: ANN001
        (out,) = ctx.saved_tensors
        gz = torch.ops.aten.threshold_backward(g, out, 0)
        gb = gz.sum_to_size(ctx.b_shape) if ctx.needs_input_grad[1] else None
        return gz, gb


def bias_act(z: Tensor, b: Tensor, activation: str) -> Tensor:
    """``act(z + b)``, in place on ``z`` (the product of a layer), fused for ReLU."""
    if activation == "relu" and z.device.type == "cpu":  # the fused kernel is the CPU's
        if torch.is_grad_enabled() and (z.requires_grad or b.requires_grad):
            return _AddReLU.apply(z, b)
        return torch.ops.aten._add_relu_(z, b)
    return ACTIVATIONS[activation](z.add_(b))


def mlp_forward_fast(
    parts: Sequence[Tensor],
    params: Sequence[Tensor],
    activation: str,
    dtype: torch.dtype | None = None,
    plain: bool = False,
) -> Tensor:
    """The forward pass of :func:`macph.learner.networks.mlp_forward` (same arguments, ``parts`` a tuple):
    whole batch with autograd, row chunks of :data:`CHUNK_ROWS` without; float32, or with ``dtype`` the
    mixed-precision layers of :func:`mlp_forward_mixed`; ``plain``: the layers of :func:`mlp_forward_plain`
    (compiled regions)."""
    whole: Callable[[Sequence[Tensor], Sequence[Tensor], str], Tensor] = (
        functools.partial(mlp_forward_mixed, dtype=dtype)
        if dtype is not None
        else (mlp_forward_plain if plain else _mlp_forward_whole)
    )
    rows = parts[0].shape[1]
    if rows >= 2 * CHUNK_ROWS and not (torch.is_grad_enabled() and any(t.requires_grad for t in (*params, *parts))):
        # No autograd (targets, APSN's distance): run the layers chunk by chunk of rows, so each
        # chunk's hidden activations stay in the core's cache between layers instead of making
        # full passes over [G, rows, hidden] tensors in memory. Rows are independent in every
        # layer, so the result is the same, bit for bit; with autograd it is no faster (the
        # backward then dominates), so gradients keep the whole-batch path.
        chunks = [
            whole([p[:, i : i + CHUNK_ROWS] for p in parts], params, activation) for i in range(0, rows, CHUNK_ROWS)
        ]
        return torch.cat(chunks, dim=1)
    return whole(parts, params, activation)


CHUNK_ROWS = 256
"""Rows per chunk of a gradient-free forward pass: [G, 256, 64] float32 activations are 64 KiB per group."""


NARROW = 16
"""Output widths below which a batched product ``[G, M, K] @ [G, K, N]`` is computed transposed."""


def bmm_oriented(a: Tensor, b: Tensor) -> Tensor:
    """``a @ b`` for ``a [G, M, K]``, ``b [G, K, N]``, each product in the orientation the BLAS does fast.

    MKL's batched GEMM is slow for a narrow output (N < :data:`NARROW`, e.g. a critic's 64 -> 1 or an
    actor's 64 -> 5 layer: 2-6 GFLOP/s on the 2026-12-17 host, 4-6x slower than the same product
    transposed), so those are computed as ``(bᵀ aᵀ)ᵀ``, a strided view of a ``[G, N, M]`` result. A
    product with K = 1 is an outer product: a broadcast multiply. The value is the same product; only the
    order of the float32 sums may differ (``bench/bmm_orientation.py`` measures each shape)."""
    M, K, N = a.shape[-2], a.shape[-1], b.shape[-1]
    if K == 1:
        return a * b
    if N < NARROW and M >= NARROW:
        return torch.bmm(b.mT, a.mT).mT
    return torch.bmm(a, b)


class _OrientedBmm(torch.autograd.Function):
    """``a @ b`` with :func:`bmm_oriented` in the forward and in both backward products
    (``∂a = g bᵀ``, ``∂b = aᵀ g``: each again oriented by its own output width)."""

    @staticmethod
    def forward(ctx, a: Tensor, b: Tensor) -> Tensor:  # noqa: ANN001 - autograd signature
        ctx.save_for_backward(a, b)
        return bmm_oriented(a, b)

    @staticmethod
    def backward(ctx, g: Tensor) -> tuple[Tensor | None, Tensor | None]:  # noqa: ANN001
        a, b = ctx.saved_tensors
        ga = bmm_oriented(g, b.mT) if ctx.needs_input_grad[0] else None
        gb = bmm_oriented(a.mT, g).contiguous() if ctx.needs_input_grad[1] else None
        return ga, gb


def matmul(a: Tensor, b: Tensor) -> Tensor:
    """Batched ``a @ b`` (:func:`bmm_oriented`), differentiable; plain ``bmm`` where neither product of the
    backward nor the forward is narrow."""
    if torch.is_grad_enabled() and (a.requires_grad or b.requires_grad):
        return _OrientedBmm.apply(a, b)
    return bmm_oriented(a, b)


def _narrow(rows: int, out: int) -> bool:
    return out < NARROW and rows >= NARROW


def linear_out(h: Tensor, W: Tensor, b: Tensor) -> Tensor:
    """The linear output layer ``h W + b`` (logits or Q), oriented: for a narrow output without autograd one
    ``baddbmm`` of the transposed product (the bias is added by the GEMM), with autograd
    :func:`matmul` and the bias."""
    if torch.is_grad_enabled() and (h.requires_grad or W.requires_grad or b.requires_grad):
        return matmul(h, W) + b
    if _narrow(h.shape[1], W.shape[-1]):
        return torch.baddbmm(b.mT, W.mT, h.mT).mT
    return torch.baddbmm(b, h, W)


def _mlp_forward_whole(parts: Sequence[Tensor], params: Sequence[Tensor], activation: str) -> Tensor:
    act = ACTIVATIONS[activation]
    n = len(params) // 2
    W0, b0 = params[0], params[1]
    small = parts[0].shape[1] <= 64
    if n == 1:
        return linear_out(parts[0], W0, b0) if len(parts) == 1 else _first_layer(parts, W0).add_(b0)
    if len(parts) == 1 and small:
        h = act(torch.baddbmm(b0, parts[0], W0))
    else:
        h = bias_act(_first_layer(parts, W0), b0, activation)
    for l in range(1, n):  # a loop over layers, not over groups
        W, b = params[2 * l], params[2 * l + 1]
        if l == n - 1:
            return linear_out(h, W, b)
        h = act(torch.baddbmm(b, h, W)) if small else bias_act(torch.bmm(h, W), b, activation)
    return h


def _first_layer(parts: Sequence[Tensor], W0: Tensor) -> Tensor:
    """``[x_0, x_1, …] W_0`` without the concatenation: each part times its block of rows of ``W_0``.
    A part that needs a gradient (the actions in the actor loss) goes through :func:`matmul`, whose
    backward computes that narrow input gradient transposed."""
    acc: Tensor | None = None
    off = 0
    for part in parts:  # at most two parts (observations, actions)
        w = W0[:, off : off + part.shape[-1]]
        if torch.is_grad_enabled() and part.requires_grad:
            p = matmul(part, w)
            acc = p if acc is None else acc + p
        else:
            acc = torch.bmm(part, w) if acc is None else acc.baddbmm_(part, w)
        off += part.shape[-1]
    if acc is None or off != W0.shape[1]:
        raise ValueError(f"mlp_forward: input width {off} does not match the first layer's fan_in {W0.shape[1]}")
    return acc


def mlp_forward_mixed(parts: Sequence[Tensor], params: Sequence[Tensor], activation: str, dtype: torch.dtype) -> Tensor:
    """Mixed precision (``LearnerConfig.precision="bf16"``): the input and hidden layers run in ``dtype``
    (bfloat16): the input and each weight and bias are cast once, the matmuls use the CPU's matrix units
    (float32 accumulation inside, bfloat16 results) and the hidden activations stay bfloat16, which halves
    the memory traffic of the elementwise passes. The output layer (64 -> 5 or 1: little to gain, and it
    sets the Q values' and logits' precision) takes the last activation back to float32. Master weights,
    gradients (autograd casts them back through the ``.to`` calls), Adam, targets and losses stay float32.
    ``bench/bf16_probe.py`` measured the alternatives: float32 activations with bf16 matmul inputs cost
    more in casts than the matmuls save."""
    n = len(params) // 2
    act = {"relu": torch.relu, "tanh": torch.tanh}[activation]
    W0, off = params[0], 0
    h: Tensor | None = None
    for part in parts:
        p = torch.bmm(part.to(dtype), W0[:, off : off + part.shape[-1]].to(dtype))
        h = p if h is None else h + p
        off += part.shape[-1]
    if h is None or off != W0.shape[1]:
        raise ValueError(f"mlp_forward: input width {off} does not match the first layer's fan_in {W0.shape[1]}")
    h = h + params[1].to(dtype)
    for l in range(1, n):
        h = act(h)
        W, b = params[2 * l], params[2 * l + 1]
        h = torch.baddbmm(b, h.float(), W) if l == n - 1 else torch.bmm(h, W.to(dtype)) + b.to(dtype)
    return h


def mlp_forward_layer_norm(parts: Sequence[Tensor], params: Sequence[Tensor], activation: str) -> Tensor:
    """The plain forward pass with LayerNorm (no gain or bias) before every hidden activation:
    ``h = act(LN(h W + b))`` (baselines' DDPG models with ``layer_norm=True``); the output layer is linear."""
    n = len(params) // 2
    W0, off, h = params[0], 0, params[1]
    for part in parts:
        h = h + torch.bmm(part, W0[:, off : off + part.shape[-1]])
        off += part.shape[-1]
    if off != W0.shape[1]:
        raise ValueError(f"mlp_forward: input width {off} does not match the first layer's fan_in {W0.shape[1]}")
    act = {"relu": torch.relu, "tanh": torch.tanh}[activation]
    for l in range(1, n):
        h = act(torch.nn.functional.layer_norm(h, h.shape[-1:]))
        h = torch.baddbmm(params[2 * l + 1], h, params[2 * l])
    return h


class _ReluFromOutput(torch.autograd.Function):
    """``relu(z)`` whose backward reads its output (``g · [out > 0]``) instead of a saved boolean mask. Under
    ``torch.compile`` the default ReLU saves ``z <= 0`` as a bool tensor, and inductor's AVX2 code stores a
    vector mask to bools one byte at a time (torch 2.13): the forward kernels became 10x slower than eager."""

    @staticmethod
    def forward(ctx, z: Tensor) -> Tensor:  # noqa: ANN001 - autograd signature
        out = z.clamp_min(0.0)
        ctx.save_for_backward(out)
        return out

    @staticmethod
    def backward(ctx, g: Tensor) -> Tensor:  # noqa: ANN001
        (out,) = ctx.saved_tensors
        return g * torch.sign(out)  # out >= 0: sign is the 0/1 mask, as a float (no bool tensor to save)


def _relu_compiled(z: Tensor) -> Tensor:
    return _ReluFromOutput.apply(z) if torch.is_grad_enabled() and z.requires_grad else torch.relu(z)


def mlp_forward_plain(parts: Sequence[Tensor], params: Sequence[Tensor], activation: str = "relu") -> Tensor:
    """The forward pass in plain out-of-place ops, for compiled regions (``torch.compile`` fuses the bias
    add and activation into the matmul's epilogue pass itself): the first layer multiplies each input part
    by its block of rows of ``W_0``, as the fast path, so the concatenated input is never built."""
    act = _relu_compiled if activation == "relu" else torch.tanh
    W0, off = params[0], 0
    h: Tensor | None = None
    for part in parts:
        p = matmul(part, W0[:, off : off + part.shape[-1]])
        h = p if h is None else h + p
        off += part.shape[-1]
    if h is None or off != W0.shape[1]:
        raise ValueError(f"mlp_forward: input width {off} does not match the first layer's fan_in {W0.shape[1]}")
    h = h + params[1]
    for l in range(1, len(params) // 2):
        h = matmul(act(h), params[2 * l]) + params[2 * l + 1]
    return h


def mlp_forward_reference(parts: Sequence[Tensor], params: Sequence[Tensor], activation: str = "relu") -> Tensor:
    """What the fast paths compute, plainly: ``h = act(h W_l + b_l)`` on the concatenated input, linear output."""
    act = {"relu": torch.relu, "tanh": torch.tanh}[activation]
    h = torch.cat(list(parts), dim=-1) if len(parts) > 1 else parts[0]
    n = len(params) // 2
    for l in range(n):
        h = torch.bmm(h, params[2 * l]) + params[2 * l + 1]
        if l < n - 1:
            h = act(h)
    return h
