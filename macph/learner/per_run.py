"""Per-run operations on the stacked learner: the responses to a change applied to a subset of the runs of one
lockstep batch (:mod:`macph.adapt`), in place, between updates.

Rows: an actor tensor's groups are ``(r, l)`` row-major (``G = R·L``), a critic tensor's ``(c, r, l)`` (``G =
C·R·L``); :func:`group_rows` turns a run mask ``[R]`` into the rows of one of them.

Adam with its own step count per run. PyTorch's Adam keeps one step count per stacked tensor, shared by every
run. A run whose networks and Adam are drawn anew (:meth:`Learner.reinitialise_runs`) must take the steps a
fresh Adam takes: ``m̂ = m/(1 − β1^k)``, ``v̂ = v/(1 − β2^k)`` with its own k = 1, 2, .... The moments' recursions
do not depend on the step count, so after the shared step :func:`fresh_adam_rows_` rewrites those runs' rows as
``θ_before − lr·m̂/(√v̂ + ε)`` (AdamW: ``θ_before·(1 − lr·wd)`` first) from the moments the step just wrote: the
arithmetic of a fresh Adam. Past :data:`OWN_STEPS` own steps both corrections are 1 to float32 and the run
rejoins the shared count.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

__all__ = ["OWN_STEPS", "group_rows", "fresh_adam_rows_", "take_rows", "put_rows"]

OWN_STEPS = 20_000
"""Own Adam steps after which a run's bias corrections equal the shared ones in float32 (β2^20000 ≈ 2e-9)."""


def group_rows(runs: Tensor, L: int, C: int = 1) -> Tensor:
    """Bool ``[C·R·L]``: the groups of the runs in ``runs`` (bool ``[R]``), ``(c, r, l)`` row-major."""
    return runs.repeat_interleave(L).repeat(C)


def take_rows(tensors: Sequence[Tensor], rows: Tensor) -> list[Tensor]:
    """Copies of ``tensors``' rows ``rows`` (bool over their first axis)."""
    return [t.detach()[rows].clone() for t in tensors]


@torch.no_grad()
def put_rows(tensors: Sequence[Tensor], rows: Tensor, values: Sequence[Tensor]) -> None:
    """``tensors[rows] = values`` in place, for each tensor."""
    for t, v in zip(tensors, values, strict=True):
        t.data[rows] = v.to(t.device, t.dtype)


@torch.no_grad()
def fresh_adam_rows_(
    opt: torch.optim.Optimizer, params: Sequence[Tensor], rows: Tensor, before: Sequence[Tensor], k: Tensor
) -> None:
    """Rewrite rows ``rows`` of ``params`` as a fresh Adam's step ``k`` (``k`` ``[n_rows]``, 1 for the first step
    after a reset) from their values ``before`` the shared step and the moments it wrote (module docstring)."""
    kk = k.to(torch.float64)
    for group in opt.param_groups:
        beta1, beta2 = group["betas"]
        lr, eps, wd = float(group["lr"]), float(group["eps"]), float(group["weight_decay"])
        decoupled = isinstance(opt, torch.optim.AdamW)
        bc1 = (1.0 - beta1**kk).to(torch.float32)
        bc2_sqrt = (1.0 - beta2**kk).sqrt().to(torch.float32)
        ids = {id(p) for p in group["params"]}
        for p, b0 in zip(params, before, strict=True):
            if id(p) not in ids:
                continue
            state = opt.state[p]
            m, v = state["exp_avg"][rows], state["exp_avg_sq"][rows]
            shape = (-1,) + (1,) * (m.dim() - 1)
            denom = v.sqrt() / bc2_sqrt.reshape(shape) + eps
            base = b0 * (1.0 - lr * wd) if (decoupled and wd) else b0
            p.data[rows] = base - (lr / bc1.reshape(shape)) * (m / denom)
