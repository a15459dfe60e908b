"""Batched MLPs with stacked parameters: one tensor per layer holds the weights of all G groups.

A group is one network of one (critic copy, run, agent): G = C·R·N, laid out ``[C, R, N]`` row-major
(C = 1 for actors and single critics, 2 for twin critics). Layer ``l`` is a weight ``[G, fan_in,
fan_out]`` and a bias ``[G, 1, fan_out]``; a forward pass over ``x [G, rows, fan_in]`` is one
batched matmul per layer, so all networks of all runs cost a handful of kernel launches instead of
G·layers small matmuls (small MLPs on a CPU are dominated by per-operation overhead).

The forward pass is a pure function of a parameter list, so the same code evaluates clean parameters,
perturbed parameters (APSN's behaviour actor) or detached parameters (the critic inside the actor loss).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

__all__ = ["layer_sizes", "init_mlp", "mlp_forward", "run_generators"]

Params = list[Tensor]
"""Flat parameter list ``[W_0, b_0, W_1, b_1, ...]``, each with a leading group axis."""


def layer_sizes(in_dim: int, out_dim: int, hidden: int = 64, n_layers: int = 2) -> list[int]:
    """Layer widths ``[in, hidden × n_layers, out]`` (2 × 64 ReLU and a linear output by default)."""
    return [in_dim] + [hidden] * n_layers + [out_dim]


def run_generators(seed: int, num_runs: int, stream: int) -> list[torch.Generator]:
    """One torch generator per run, derived from ``(seed, run, stream)`` with numpy's SeedSequence.

    Run r's initial networks then depend only on ``(seed, r)``, not on how many runs share the batch.
    """
    gens = []
    for r in range(num_runs):
        s = np.random.SeedSequence(entropy=seed, spawn_key=(r, stream)).generate_state(2, dtype=np.uint32)
        g = torch.Generator()
        g.manual_seed(int(s[0]) << 32 | int(s[1]))
        gens.append(g)
    return gens


def init_mlp(sizes: Sequence[int], lead: tuple[int, int, int], generators: Sequence[torch.Generator]) -> Params:
    """Stacked parameters for ``C·R·N`` MLPs with TF1's default initialisation.

    ``lead = (C, R, N)``; ``generators[r]`` draws run r's slice, so runs are initialised independently.
    Weights are Glorot/Xavier uniform ``U(±sqrt(6 / (fan_in + fan_out)))`` (TF1
    ``fully_connected``'s default), biases are zero. Returns ``[W_0, b_0, ...]`` with
    ``W_l [C·R·N, fan_in, fan_out]`` and ``b_l [C·R·N, 1, fan_out]``, contiguous, float32.
    """
    C, R, N = lead
    if len(generators) != R:
        raise ValueError(f"init_mlp: need one generator per run ({R}), got {len(generators)}")
    params: Params = []
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
        limit = math.sqrt(6.0 / (fan_in + fan_out))
        w = torch.empty(C, R, N, fan_in, fan_out)
        for r, g in enumerate(generators):  # initialisation only, not on the hot path
            w[:, r].uniform_(-limit, limit, generator=g)
        params.append(w.reshape(C * R * N, fan_in, fan_out))
        params.append(torch.zeros(C * R * N, 1, fan_out))
    return params


_ACTIVATIONS = {"relu": torch.relu_, "tanh": torch.tanh_}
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


def _bias_act(z: Tensor, b: Tensor, activation: str) -> Tensor:
    """``act(z + b)``, in place on ``z`` (the product of a layer), fused for ReLU."""
    if activation == "relu":
        if torch.is_grad_enabled() and (z.requires_grad or b.requires_grad):
            return _AddReLU.apply(z, b)
        return torch.ops.aten._add_relu_(z, b)
    return _ACTIVATIONS[activation](z.add_(b))


def mlp_forward(
    params: Sequence[Tensor],
    x: Tensor | Sequence[Tensor],
    activation: str = "relu",
    layer_norm: bool = False,
    matmul_dtype: torch.dtype | None = None,
) -> Tensor:
    """Forward pass of G stacked MLPs: ``x [G, rows, fan_in] -> [G, rows, out]``.

    ``x`` may also be a sequence of parts ``[G, rows, d_k]`` with ``Σ d_k = fan_in`` (e.g. a critic's
    observations and actions): the first layer then multiplies each part by its block of rows of
    ``W_0`` and accumulates, which equals the product with the concatenated input but never builds
    it (no copy of the inputs, and autograd computes input gradients only for parts that need them).

    ``activation`` (``relu``, the default, or ``tanh``) after every layer but the last (linear output:
    logits for actors, Q for critics). Each hidden layer is ``bmm`` then the broadcast bias add and
    the activation in one in-place pass (torch's fused ``_add_relu_`` kernel for ReLU): on CPU this is
    faster than ``baddbmm`` (which first copies the broadcast bias into the output), except for a few
    rows (acting), where one fused ``baddbmm`` call is cheaper. In place is autograd-safe: ``bmm``'s
    backward needs its inputs, not its output, and ReLU's (tanh's) backward needs only its result.
    """
    if activation not in _ACTIVATIONS:
        raise ValueError(f"mlp_forward: activation must be one of {sorted(_ACTIVATIONS)}, got {activation!r}")
    parts = (x,) if isinstance(x, Tensor) else tuple(x)
    if layer_norm:
        return _mlp_forward_layer_norm(parts, params, activation)
    if matmul_dtype is not None and parts[0].shape[1] > 64:
        return _mlp_forward_mixed(parts, params, activation, matmul_dtype)
    rows = parts[0].shape[1]
    if rows >= 2 * _CHUNK_ROWS and not (torch.is_grad_enabled() and any(t.requires_grad for t in (*params, *parts))):
        # No autograd (targets, APSN's distance): run the layers chunk by chunk of rows, so each
        # chunk's hidden activations stay in the core's cache between layers instead of making
        # full passes over [G, rows, hidden] tensors in memory. Rows are independent in every
        # layer, so the result is the same, bit for bit; with autograd it is no faster (the
        # backward then dominates), so gradients keep the whole-batch path.
        chunks = [
            _mlp_forward([p[:, i : i + _CHUNK_ROWS] for p in parts], params, activation)
            for i in range(0, rows, _CHUNK_ROWS)
        ]
        return torch.cat(chunks, dim=1)
    return _mlp_forward(parts, params, activation)


_CHUNK_ROWS = 256
"""Rows per chunk of a gradient-free forward pass: [G, 256, 64] float32 activations are 64 KiB per group."""


def _mlp_forward(parts: Sequence[Tensor], params: Sequence[Tensor], activation: str) -> Tensor:
    act = _ACTIVATIONS[activation]
    n = len(params) // 2
    W0, b0 = params[0], params[1]
    small = parts[0].shape[1] <= 64
    if len(parts) == 1 and small:
        h = torch.baddbmm(b0, parts[0], W0)
        if n > 1:
            h = act(h)
    else:
        acc: Tensor | None = None
        off = 0
        for part in parts:  # at most two parts (observations, actions)
            w = W0[:, off : off + part.shape[-1]]
            acc = torch.bmm(part, w) if acc is None else acc.baddbmm_(part, w)
            off += part.shape[-1]
        if acc is None or off != W0.shape[1]:
            raise ValueError(f"mlp_forward: input width {off} does not match the first layer's fan_in {W0.shape[1]}")
        h = _bias_act(acc, b0, activation) if n > 1 else acc.add_(b0)
    for l in range(1, n):  # a loop over layers, not over groups
        W, b = params[2 * l], params[2 * l + 1]
        last = l == n - 1
        if small:
            h = torch.baddbmm(b, h, W)
            if not last:
                h = act(h)
        elif last:
            h = torch.bmm(h, W).add_(b)
        else:
            h = _bias_act(torch.bmm(h, W), b, activation)
    return h


def _mlp_forward_mixed(
    parts: Sequence[Tensor], params: Sequence[Tensor], activation: str, dtype: torch.dtype
) -> Tensor:
    """Mixed precision (``LearnerConfig.precision="bf16"``): the input and hidden layers' matmuls take
    ``dtype`` (bfloat16) inputs, which the CPU's matrix units multiply with float32 accumulation; their
    products are rounded to ``dtype`` and widened back to float32, where the bias, the activation and
    everything else stay (master weights, gradients, Adam, losses). The output layer (64 -> 5 or 1: little
    to gain, and it sets the Q values' precision) stays float32. Autograd casts gradients back to float32
    through the ``.to`` calls."""
    n = len(params) // 2
    act = {"relu": torch.relu, "tanh": torch.tanh}[activation]
    W0, off = params[0], 0
    acc: Tensor | None = None
    for part in parts:
        p = torch.bmm(part.to(dtype), W0[:, off : off + part.shape[-1]].to(dtype)).float()
        acc = p if acc is None else acc + p
        off += part.shape[-1]
    if acc is None or off != W0.shape[1]:
        raise ValueError(f"mlp_forward: input width {off} does not match the first layer's fan_in {W0.shape[1]}")
    h = acc + params[1]
    for l in range(1, n):
        h = act(h)
        W, b = params[2 * l], params[2 * l + 1]
        if l == n - 1:
            h = torch.baddbmm(b, h, W)
        else:
            h = torch.bmm(h.to(dtype), W.to(dtype)).float() + b
    return h


def _mlp_forward_layer_norm(parts: Sequence[Tensor], params: Sequence[Tensor], activation: str) -> Tensor:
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
