"""The arithmetic of the adaptation mechanisms (docs/readings.md, "Adaptation mechanisms"), on stacked parameters,
between updates.

:meth:`macph.learner.learner.Learner._adapt` and :meth:`~macph.learner.learner.Learner._sample` decide when;
these functions say what, on the layouts of :mod:`macph.learner.networks` (weight ``[G, fan_in, fan_out]``,
bias ``[G, 1, fan_out]``, groups row-major ``[C, R, L]``). Everything changes parameters and optimiser state
in place, so the optimisers, the acting views and the compiled update functions keep pointing at the same
tensors (no recompilation).

Random numbers: a mechanism's fresh draws for run r come from a generator seeded with
``derived_seed(seed, r, stream, n)``, n the learner's update count at the event (:func:`event_generators`).
They depend on nothing but the run's own seed and the event, so runs stay independent (run r's reset is the
same whatever the other runs hold or how many there are), and no generator state needs saving: the update
count is in :meth:`~macph.learner.learner.Learner.state_dict`, so a resumed training draws the same.

- :func:`shrink_perturb_`: θ ← λθ + σθ_fresh (Ash & Adams 2020); a reset (Nikishin et al. 2022) is λ = 0, σ = 1.
- :func:`zero_optimizer_state_`: a fresh Adam (moments and step count zero).
- :func:`hidden_activations`, :func:`dormant_units`, :func:`recycle_`: ReDo (Sokar et al. 2023), as
  google/dopamine's ``labs/redo/weight_recyclers.py``.
- :func:`ere_eta`, :func:`ere_window`: ERE's recent window (Wang & Ross 2019), as the authors' code.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from macph.learner.networks import derived_seed

__all__ = [
    "STREAM_RESET",
    "STREAM_SHRINK_PERTURB",
    "STREAM_REDO",
    "STREAM_RESPONSE",
    "event_generators",
    "shrink_perturb_",
    "zero_optimizer_state_",
    "hidden_activations",
    "dormant_units",
    "dormant_fraction",
    "recycle_",
    "ere_eta",
    "ere_window",
]

STREAM_RESET = 1
"""Stream key of the resets' fresh networks (stream 0 is the learner's initial networks)."""
STREAM_SHRINK_PERTURB = 2
"""Stream key of shrink-and-perturb's fresh networks."""
STREAM_REDO = 3
"""Stream key of ReDo's fresh incoming weights."""
STREAM_RESPONSE = 4
"""Stream key of the networks drawn anew by a response to a change (:meth:`Learner.reinitialise_runs`)."""


def event_generators(seed: int, num_runs: int, stream: int, n: int) -> list[torch.Generator]:
    """One CPU generator per run for the mechanism event ``(stream, n)``: run r's is seeded with
    ``derived_seed(seed, r, stream, n)``, so its draws depend only on its own seed and the event."""
    gens = []
    for r in range(num_runs):
        g = torch.Generator()
        g.manual_seed(derived_seed(seed, r, stream, n))
        gens.append(g)
    return gens


@torch.no_grad()
def shrink_perturb_(params: Sequence[Tensor], fresh: Sequence[Tensor], shrink: float, perturb: float) -> None:
    """``θ ← shrink·θ + perturb·θ_fresh`` for every tensor, in place; ``shrink = 0, perturb = 1`` copies the
    fresh values exactly (a reset: a non-finite θ does not survive it)."""
    for p, f in zip(params, fresh, strict=True):
        if shrink == 0.0 and perturb == 1.0:
            p.copy_(f)
        else:
            p.mul_(shrink).add_(f, alpha=perturb)


@torch.no_grad()
def zero_optimizer_state_(opt: torch.optim.Optimizer) -> None:
    """Zero every state tensor of ``opt`` in place (Adam: ``exp_avg``, ``exp_avg_sq`` and ``step``): its next
    step is exactly a fresh optimiser's first (which starts from zero moments and step 0 too)."""
    for state in opt.state.values():
        for value in state.values():
            if isinstance(value, Tensor):
                value.zero_()


@torch.no_grad()
def hidden_activations(
    params: Sequence[Tensor], parts: Sequence[Tensor], activation: str, layer_norm: bool = False
) -> list[Tensor]:
    """The output of every hidden layer's activation, ``[G, rows, hidden]`` each, for inputs ``parts``
    (``[G, rows, d_k]``, Σ d_k = fan_in, as :func:`macph.learner.networks.mlp_forward` takes them): the
    quantities ReDo scores (dopamine scores the activation layers' outputs). Plain ops, no autograd."""
    act = {"relu": torch.relu, "tanh": torch.tanh}[activation]
    W0, off = params[0], 0
    h = params[1]
    for part in parts:
        h = h + torch.bmm(part, W0[:, off : off + part.shape[-1]])
        off += part.shape[-1]
    if off != W0.shape[1]:
        raise ValueError(f"hidden_activations: input width {off} does not match the first layer's fan_in {W0.shape[1]}")
    out = []
    for l in range(1, len(params) // 2):
        if layer_norm:
            h = torch.nn.functional.layer_norm(h, h.shape[-1:])
        h = act(h)
        out.append(h)
        h = torch.baddbmm(params[2 * l + 1], h, params[2 * l])
    return out


@torch.no_grad()
def dormant_units(h: Tensor, tau: float) -> Tensor:
    """ReDo's dormant units of one layer, bool ``[G, hidden]``, from its activations ``h [G, rows, hidden]``.

    Unit i's score is ``s_i = mean_rows |h_i| / (mean_j mean_rows |h_j| + 1e-9)`` (its mean absolute activation
    over the batch divided by the layer's mean of that, per group; dopamine's ``estimate_neuron_score``), and
    the unit is dormant when ``s_i ≤ tau``. A layer whose units are all silent scores 0 everywhere: all dormant.
    """
    s = h.abs().mean(dim=1)  # [G, H]
    s = s / (s.mean(dim=-1, keepdim=True) + 1e-9)
    return s <= tau


def dormant_fraction(dead: Sequence[Tensor]) -> Tensor:
    """The fraction of a network's hidden units that are dormant, ``[G]``, over all its hidden layers."""
    return torch.cat(list(dead), dim=-1).to(torch.float32).mean(dim=-1)


@torch.no_grad()
def recycle_(
    params: Sequence[Tensor], opt: torch.optim.Optimizer, dead: Sequence[Tensor], fresh: Sequence[Tensor]
) -> None:
    """ReDo's recycling of the dormant units ``dead[l]`` (bool ``[G, hidden]``, hidden layer l), in place.

    For each dormant unit j of hidden layer l: its incoming weights ``W_l[:, :, j]`` take the fresh values
    ``fresh[2l][:, :, j]`` (a new Glorot-uniform draw of the whole layer, from the run's generator), its bias
    ``b_l[:, 0, j]`` becomes 0, its outgoing weights ``W_{l+1}[:, j, :]`` become 0, and the Adam moments of
    all of those become 0 (the step count stays: the optimiser's, shared by every unit). As dopamine's
    ``NeuronRecycler``: every incoming re-initialisation first, then every outgoing zeroing (a weight between
    two recycled units ends at 0). Dopamine keeps the bias's moments (its masks skip 1-d parameters); here
    they are zeroed with the bias. Units that are not dormant, and other groups, are untouched.
    """
    if len(dead) != len(params) // 2 - 1:
        raise ValueError(f"recycle_: {len(dead)} masks for {len(params) // 2 - 1} hidden layers")

    def clear_moments(p: Tensor, mask: Tensor) -> None:
        for value in opt.state.get(p, {}).values():
            if isinstance(value, Tensor) and value.shape == p.shape:  # the moments, not the step count
                value.masked_fill_(mask, 0.0)

    for l, d in enumerate(dead):
        inc = d.unsqueeze(1)  # [G, 1, H]: unit j's column of W_l, its entry of b_l
        W, b = params[2 * l], params[2 * l + 1]
        W.copy_(torch.where(inc, fresh[2 * l], W))
        b.masked_fill_(inc, 0.0)
        clear_moments(W, inc)
        clear_moments(b, inc)
    for l, d in enumerate(dead):
        out = d.unsqueeze(2)  # [G, H, 1]: unit j's row of W_{l+1}
        W_next = params[2 * l + 2]
        W_next.masked_fill_(out, 0.0)
        clear_moments(W_next, out)


def ere_eta(eta0: float, progress: float, anneal: bool) -> float:
    """ERE's η at training ``progress`` in [0, 1]: ``η_0 + (1 − η_0)·progress`` (linear annealing to 1, the
    authors' ``compute_current_eta``), or η_0 throughout without ``anneal``."""
    if not anneal:
        return float(eta0)
    p = min(max(float(progress), 0.0), 1.0)
    return float(eta0) + (1.0 - float(eta0)) * p


def ere_window(k: int, burst: int, eta: float, capacity: int, c_min: int) -> int:
    """c_k = max(⌊N·η^(k·1000/K)⌋, c_min), the window of the k-th update (k = 0 … K − 1) of a burst of K
    updates, N = the buffer's capacity (the authors' ``get_ck_list_exp``, old data first, then the floor at
    c_min). The buffer draws from its newest min(c_k, stored) transitions."""
    if not 0 <= k < burst:
        raise ValueError(f"ere_window: k must be in [0, {burst}), got {k}")
    return max(int(capacity * eta ** (k * 1000 / burst)), int(c_min))
