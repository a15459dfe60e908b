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

from macph.learner.kernels import (
    ACTIVATIONS,
    mlp_forward_fast,
    mlp_forward_layer_norm,
)

__all__ = ["layer_sizes", "init_mlp", "mlp_forward", "run_generators", "derived_seed"]

Params = list[Tensor]
"""Flat parameter list ``[W_0, b_0, W_1, b_1, ...]``, each with a leading group axis."""


def layer_sizes(in_dim: int, out_dim: int, hidden: int = 64, n_layers: int = 2) -> list[int]:
    """Layer widths ``[in, hidden × n_layers, out]`` (2 × 64 ReLU and a linear output by default)."""
    return [in_dim] + [hidden] * n_layers + [out_dim]


def derived_seed(seed: int, *key: int) -> int:
    """A 64-bit torch seed for the stream ``key`` of ``seed`` (numpy's SeedSequence with ``spawn_key=key``):
    the one seed derivation of the learner."""
    s = np.random.SeedSequence(entropy=seed, spawn_key=key).generate_state(2, dtype=np.uint32)
    return int(s[0]) << 32 | int(s[1])


def run_generators(seed: int, num_runs: int, stream: int) -> list[torch.Generator]:
    """One torch generator per run, seeded with ``derived_seed(seed, run, stream)``.

    Run r's initial networks then depend only on ``(seed, r)``, not on how many runs share the batch.
    """
    gens = []
    for r in range(num_runs):
        g = torch.Generator()
        g.manual_seed(derived_seed(seed, r, stream))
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
    The kernels live in :mod:`macph.learner.kernels`, beside a plain reference they are tested equal to.
    """
    if activation not in ACTIVATIONS:
        raise ValueError(f"mlp_forward: activation must be one of {sorted(ACTIVATIONS)}, got {activation!r}")
    parts = (x,) if isinstance(x, Tensor) else tuple(x)
    if layer_norm:
        return mlp_forward_layer_norm(parts, params, activation)
    mixed = matmul_dtype is not None and parts[0].shape[1] > 64  # acting-sized inputs stay float32
    # compiled regions take plain ops: inductor fuses bias, activation and casts itself
    return mlp_forward_fast(parts, params, activation, matmul_dtype if mixed else None, torch.compiler.is_compiling())
