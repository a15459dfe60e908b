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

__all__ = ["layer_sizes", "init_mlp", "mlp_forward", "run_generators", "group_slice"]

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


def mlp_forward(params: Sequence[Tensor], x: Tensor | Sequence[Tensor], activation: str = "relu") -> Tensor:
    """Forward pass of G stacked MLPs: ``x [G, rows, fan_in] -> [G, rows, out]``.

    ``x`` may also be a sequence of parts ``[G, rows, d_k]`` with ``Σ d_k = fan_in`` (e.g. a critic's
    observations and actions): the first layer then multiplies each part by its block of rows of
    ``W_0`` and accumulates, which equals the product with the concatenated input but never builds
    it (no copy of the inputs, and autograd computes input gradients only for parts that need them).

    ``activation`` (``relu``, the default, or ``tanh``) after every layer but the last (linear output:
    logits for actors, Q for critics). Each layer
    is ``bmm`` then an in-place broadcast bias add and ReLU: on CPU this is faster than ``baddbmm``
    (which first copies the broadcast bias into the output), except for a few rows (acting), where
    one fused call is cheaper. In place is autograd-safe: ``bmm``'s backward needs its inputs, not
    its output, and ReLU's backward needs only its result.
    """
    act = _ACTIVATIONS[activation]
    n = len(params) // 2
    parts = (x,) if isinstance(x, Tensor) else tuple(x)
    W0, b0 = params[0], params[1]
    if len(parts) == 1 and parts[0].shape[1] <= 64:
        h = torch.baddbmm(b0, parts[0], W0)
    else:
        h, off = None, 0
        for part in parts:  # at most two parts (observations, actions)
            w = W0[:, off : off + part.shape[-1]]
            h = torch.bmm(part, w) if h is None else h.baddbmm_(part, w)
            off += part.shape[-1]
        if off != W0.shape[1]:
            raise ValueError(f"mlp_forward: input width {off} does not match the first layer's fan_in {W0.shape[1]}")
        h = h.add_(b0)
    small = h.shape[1] <= 64
    for l in range(1, n):  # a loop over layers, not over groups
        h = act(h)
        if small:
            h = torch.baddbmm(params[2 * l + 1], h, params[2 * l])
        else:
            h = torch.bmm(h, params[2 * l]).add_(params[2 * l + 1])
    return h


def group_slice(params: Sequence[Tensor], start: int, stop: int) -> Params:
    """Views of groups ``start:stop`` of every tensor (e.g. critic 1 of a twin: ``0:R·N``)."""
    return [p[start:stop] for p in params]
