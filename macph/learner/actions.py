"""The actor's action heads: softmax (a point on each head's simplex) or tanh (a point of a box), per slot.

An actor outputs ``z [G, rows, act_dim]`` (G = R·L groups). Each action slot of each agent is one of two kinds:

- **softmax**: the slot belongs to a categorical head (``EnvSpec.act_heads``); the action is the head's softmax
  (greedy), its Gumbel-softmax sample (MADDPG's behaviour, target and policy-gradient actions), or, for an env's
  ``Box`` agent under ``learner.action=softmax``, that simplex point scaled into the box, ``low + (high − low)·p``.
- **tanh**: the action is the deterministic ``mid + half·tanh(z)`` (``mid = (low + high)/2``, ``half = (high −
  low)/2``): every point of ``[low, high]`` is reached (DDPG/TD3's actor). Its exploration is Gaussian noise of
  std ``σ·half`` clipped to the box (:func:`add_action_noise`); MATD3's target smoothing adds clipped noise in
  the same units and clips to the box (:func:`smooth_target`, TD3's ``policy_noise``/``noise_clip`` times
  ``max_action``).

The actions are in the env's units, so the critic sees what the env receives. :func:`head_kinds` is the one place
that reads ``LearnerConfig.action``; :func:`action_layout` turns its answer into group-layout tensors, or None when
every slot is a softmax slot in ``[0, 1]`` (the built-in worlds' soft actions, the paper's), so that the learner's
arithmetic, and its random streams, are then exactly what they were before tanh heads existed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from macph.learner.losses import add_target_noise, gumbel_softmax, head_softmax
from macph.spec import EnvSpec

__all__ = [
    "ActionLayout",
    "action_layout",
    "add_action_noise",
    "head_kinds",
    "normalised",
    "smooth_target",
    "to_actions",
]


def head_kinds(action: str | Sequence[str], spec: EnvSpec) -> tuple[tuple[str, ...], ...]:
    """``softmax`` or ``tanh`` per agent and action slot ``[N][act_dim]`` for ``LearnerConfig.action``.

    ``auto``: tanh for an env's ``box`` agents, softmax for ``discrete`` agents and the built-in worlds. A list gives
    one kind per head of ``spec.act_heads`` (a third-party env has one head per agent, so one entry). A tanh head
    for a ``discrete`` agent is refused: its env takes an arg-max, which a tanh point does not choose."""
    N, heads = spec.n_agents, tuple(spec.act_heads)
    per_head: tuple[str, ...] | None = None
    if not isinstance(action, str):
        per_head = tuple(action)
        if len(per_head) != len(heads):
            raise ValueError(
                f"learner.action gives {len(per_head)} head kind(s) {list(per_head)} for {len(heads)} action head(s) "
                f"{list(heads)}; give one per head, or one word for all"
            )
    kinds: list[tuple[str, ...]] = []
    for i in range(N):
        space = None if spec.act_spaces is None else spec.act_spaces[i]
        if per_head is not None:
            row = tuple(k for k, h in zip(per_head, heads) for _ in range(h))
        elif action == "auto":
            row = ("tanh" if space == "box" else "softmax",) * spec.act_dim
        elif action in ("softmax", "tanh"):
            row = (action,) * spec.act_dim
        else:
            raise ValueError(f"learner.action must be 'auto', 'softmax', 'tanh' or one per head, got {action!r}")
        if space == "discrete" and "tanh" in row:
            raise ValueError(
                f"learner.action={action!r}: agent {i} has Discrete actions, which a tanh head cannot choose among "
                f"(the env takes an arg-max); use learner.action=auto (tanh for Box agents, softmax for Discrete ones)"
            )
        kinds.append(row)
    return tuple(kinds)


@dataclass(frozen=True)
class ActionLayout:
    """Group-layout tensors of the action heads, ``[G, 1, act_dim]`` each (G = R·L, groups ``(r, l)`` row-major)."""

    tanh: Tensor
    """bool: a tanh slot (False: softmax, or padding)."""
    low: Tensor
    """float: the slot's lower bound (tanh slots, and softmax slots of a Box agent; 0 elsewhere, padding too)."""
    high: Tensor
    """float: the slot's upper bound (1 on softmax slots of the built-in worlds, 0 on padding)."""
    scale_softmax: bool
    """Some softmax slot has bounds other than [0, 1] (a Box agent under ``learner.action=softmax``)."""
    any_tanh: bool
    """Some slot is a tanh slot."""

    @property
    def mid(self) -> Tensor:
        """``(low + high) / 2``."""
        return (self.low + self.high) * 0.5

    @property
    def half(self) -> Tensor:
        """``(high − low) / 2``, the unit of the noise (0 on padding, which the noise then leaves at 0)."""
        return (self.high - self.low) * 0.5


def action_layout(
    kinds: tuple[tuple[str, ...], ...], spec: EnvSpec, num_runs: int, groups: int, device: torch.device | str = "cpu"
) -> ActionLayout | None:
    """The tensors of :func:`head_kinds`' answer for ``num_runs`` runs and ``groups`` agent groups (N, or 1 with
    shared parameters, which needs every agent alike), or None when every slot is a softmax slot in [0, 1]."""
    N, ad = spec.n_agents, spec.act_dim
    mask = spec.act_mask or tuple((True,) * ad for _ in range(N))
    tanh_rows, low_rows, high_rows = [], [], []
    for i in range(N):
        lo, hi = spec.bounds(i)
        box = spec.act_spaces is not None and spec.act_spaces[i] == "box"
        tanh_rows.append([kinds[i][k] == "tanh" and mask[i][k] for k in range(ad)])
        # a slot's bounds: 0 and 0 on padding; the box's on a tanh slot and on a Box agent's softmax slot (the
        # simplex point is scaled into the box); [0, 1] on the built-in worlds' and Discrete agents' softmax slots
        bounds = [
            (0.0, 0.0)
            if not mask[i][k]
            else (float(lo[k]), float(hi[k]))
            if box or kinds[i][k] == "tanh"
            else (0.0, 1.0)
            for k in range(ad)
        ]
        low_rows.append([b[0] for b in bounds])
        high_rows.append([b[1] for b in bounds])
    tanh = torch.tensor(tanh_rows, dtype=torch.bool)
    low = torch.tensor(low_rows, dtype=torch.float32)
    high = torch.tensor(high_rows, dtype=torch.float32)
    soft = ~tanh & torch.tensor(mask, dtype=torch.bool)
    scale_softmax = bool(((low != 0) | (high != 1))[soft].any())
    any_tanh = bool(tanh.any())
    if not any_tanh and not scale_softmax:
        return None
    if groups == 1 and N > 1:
        if not (bool((tanh == tanh[0]).all()) and bool((low == low[0]).all()) and bool((high == high[0]).all())):
            raise ValueError(
                "share_params: the agents' action heads or bounds differ, so one shared actor cannot serve them; "
                "train without learner.share_params"
            )
        tanh, low, high = tanh[:1], low[:1], high[:1]
    elif groups != N:
        raise ValueError(f"action_layout: {groups} agent groups for {N} agents")

    def lay(x: Tensor) -> Tensor:
        return x.unsqueeze(1).repeat(num_runs, 1, 1).to(device)  # [G, 1, ad], groups (r, l)

    return ActionLayout(lay(tanh), lay(low), lay(high), scale_softmax, any_tanh)


def to_actions(logits: Tensor, heads: Sequence[int], layout: ActionLayout | None, u: Tensor | None = None) -> Tensor:
    """The actions of actor outputs ``logits [G, rows, act_dim]``, in the env's units.

    Softmax slots: the per-head softmax (``u`` None) or the Gumbel-softmax sample with ``u ~ U[0, 1)`` (then scaled
    into a Box agent's bounds); tanh slots: ``mid + half·tanh(z)`` (deterministic; ``u`` is not used there)."""
    p = head_softmax(logits, heads) if u is None else gumbel_softmax(logits, heads, u)
    if layout is None:
        return p
    if layout.scale_softmax:
        p = layout.low + (layout.high - layout.low) * p
    if not layout.any_tanh:
        return p
    return torch.where(layout.tanh, layout.mid + layout.half * torch.tanh(logits), p)


def normalised(logits: Tensor, heads: Sequence[int], layout: ActionLayout | None, u: Tensor | None = None) -> Tensor:
    """What APSN's distance compares (docs/readings.md, "Continuous actions"): the softmax (or the Gumbel sample
    with ``u``) on softmax slots, and ``tanh(z)``, the action in units of its half-range, on tanh slots."""
    p = head_softmax(logits, heads) if u is None else gumbel_softmax(logits, heads, u)
    if layout is None or not layout.any_tanh:
        return p
    return torch.where(layout.tanh, torch.tanh(logits), p)


def add_action_noise(a: Tensor, layout: ActionLayout, sigma: float, eps: Tensor) -> Tensor:
    """Gaussian exploration on tanh slots: ``clip(a + σ·half·ε, low, high)``, ``ε ~ N(0, 1)`` of ``a``'s shape;
    softmax slots are returned unchanged (their noise is the Gumbel sample)."""
    noisy = torch.maximum(torch.minimum(a + (sigma * layout.half) * eps, layout.high), layout.low)
    return torch.where(layout.tanh, noisy, a)


def smooth_target(a: Tensor, std: float, clip: float, eps: Tensor, layout: ActionLayout | None) -> Tensor:
    """MATD3's target policy smoothing with ``ε ~ N(0, 1)``: on tanh slots TD3's ``clip(a' + half·clip(std·ε,
    −clip, clip), low, high)`` (its ``policy_noise`` and ``noise_clip`` are multiplied by ``max_action``, and the
    target action is clamped to the box); on softmax slots the official MATD3 code's ``a' + clip(std·ε, −clip,
    clip)``, neither re-clipped nor renormalised (:func:`~macph.learner.losses.add_target_noise`)."""
    soft = add_target_noise(a, std, clip, eps)
    if layout is None or not layout.any_tanh:
        return soft
    if std == 0.0:
        return a
    box = a + layout.half * (eps * std).clamp(-clip, clip)
    box = torch.maximum(torch.minimum(box, layout.high), layout.low)
    return torch.where(layout.tanh, box, soft)
