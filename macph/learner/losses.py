"""Pure loss and action-distribution functions of the learner (no state, no switches).

Shapes are checked on entry: a silent broadcast between a ``[G, B]`` TD error and a ``[G, 1]`` weight
would train the wrong thing without any error. Equation numbers refer to the MACPH paper (section 3
holds Eqs. 1-3, so the critic target is Eq. 5, the IS-weighted MSE Eq. 9, the Huber loss Eq. 15 and the
IS-weighted Huber critic loss Eq. 16).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from macph.learner.kernels import softmax_last

__all__ = [
    "huber",
    "mse",
    "critic_loss",
    "gumbel_softmax",
    "head_softmax",
    "add_target_noise",
]


def _check_same_shape(a: Tensor, b: Tensor, names: str) -> None:
    if a.shape != b.shape:
        raise ValueError(f"{names}: shapes differ, {tuple(a.shape)} vs {tuple(b.shape)}")


def huber(td: Tensor, delta: float) -> Tensor:
    """Elementwise Huber loss of the paper (Eq. 15), same shape as ``td``.

    ``L(δ) = ½δ²`` for ``|δ| ≤ Δ`` and ``Δ(|δ| − ½Δ)`` otherwise. The ½ makes the two pieces meet
    with matching value and slope at ``|δ| = Δ``; the gradient is ``δ`` inside and ``±Δ`` outside.
    (This equals ``torch.nn.functional.huber_loss(..., reduction='none', delta=Δ)``.)
    """
    if not delta > 0:
        raise ValueError(f"huber: delta must be > 0, got {delta}")
    a = td.abs()
    quad = torch.clamp(a, max=delta)
    # quad = min(|δ|, Δ); lin = |δ| − quad: ½quad² + Δ·lin is ½δ² inside and Δ|δ| − ½Δ² outside.
    return 0.5 * quad * quad + delta * (a - quad)


def mse(td: Tensor) -> Tensor:
    """Elementwise squared TD error ``δ²`` (no ½, see :func:`critic_loss`), same shape as ``td``."""
    return td * td


def critic_loss(kind: str, td: Tensor, weights: Tensor, delta: float = 1.0) -> Tensor:
    """IS-weighted critic loss, one value per group: ``mean_B(w · L(δ))``, shape ``td.shape[:-1]``.

    ``td`` and ``weights`` are ``[..., B]`` (the batch on the last axis); the result keeps the leading
    (critic, run, agent) axes so that summing it over groups gives every group exactly the gradient
    of its own loss.

    - ``kind="mse"``: ``mean(w·δ²)`` (paper Eq. 9) **without** a ½ factor, because the original MADDPG
      code minimises ``mean(square(q − y))``; with Adam the factor would only matter through the
      gradient clip (0.5 per tensor), which we keep faithful to that code.
    - ``kind="huber"``: ``mean(w·L_Huber(δ))`` (paper Eq. 16), with the paper's ½δ² inside ``Δ``
      (Eq. 15). So for small errors Huber's gradient is half of MSE's, as in the paper's definition.
    """
    _check_same_shape(td, weights, "critic_loss(td, weights)")
    if kind == "mse":
        per = mse(td)
    elif kind == "huber":
        per = huber(td, delta)
    else:
        raise ValueError(f"critic_loss: kind must be 'mse' or 'huber', got {kind!r}")
    return (weights * per).mean(dim=-1)


def _split_heads(x: Tensor, heads: Sequence[int]) -> Sequence[Tensor]:
    if x.shape[-1] != sum(heads):
        raise ValueError(f"last axis {x.shape[-1]} does not match the action heads {tuple(heads)} (sum {sum(heads)})")
    if len(heads) == 1:
        return (x,)
    return torch.split(x, list(heads), dim=-1)


def head_softmax(logits: Tensor, heads: Sequence[int]) -> Tensor:
    """Softmax over each action head separately (the original's ``mode()``), same shape as ``logits``."""
    parts = _split_heads(logits, heads)
    if len(parts) == 1:
        return softmax_last(logits)
    return torch.cat([softmax_last(p) for p in parts], dim=-1)


def gumbel_softmax(logits: Tensor, heads: Sequence[int], u: Tensor) -> Tensor:
    """Soft Gumbel-softmax sample per head, temperature 1, as the original MADDPG.

    ``softmax(logits − log(−log u))`` on each head, ``u ~ U[0, 1)`` of the logits' shape (given, so this
    stays a pure function). Computed as ``exp(logits − max) / (−log u)``, normalised per head, which is
    the same value without the double log; an exact ``u = 0`` gives that entry weight 0, which is also
    the original's value (its logit becomes −∞). No straight-through, no hard one-hot: the soft vector is
    what is acted with, stored and fed to the critics.
    """
    _check_same_shape(logits, u, "gumbel_softmax(logits, u)")
    e = torch.log(u).neg_()  # −log u ~ Exp(1); no gradient flows into u
    if len(heads) == 1:
        _split_heads(logits, heads)
        return softmax_last(logits, e)
    parts = _split_heads(logits, heads)
    scales = torch.split(e, list(heads), dim=-1)
    return torch.cat([softmax_last(p, s) for p, s in zip(parts, scales)], dim=-1)


def add_target_noise(a: Tensor, std: float, clip: float, eps: Tensor) -> Tensor:
    """MATD3 target policy smoothing: ``a + clip(std·ε, −clip, clip)`` on every component, ``ε ~ N(0, 1)``
    of ``a``'s shape (given, so this stays a pure function).

    As the official MATD3 code, the soft action is not re-clipped or renormalised afterwards.
    Returns ``a`` itself when ``std == 0``.
    """
    if std == 0.0:
        return a
    _check_same_shape(a, eps, "add_target_noise(a, eps)")
    return a + (eps * std).clamp(-clip, clip)
