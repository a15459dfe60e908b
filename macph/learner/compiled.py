"""The update's pure tensor arithmetic under ``torch.compile`` (``LearnerConfig.compile``).

:meth:`macph.learner.learner.Learner.update` draws every random number first and then calls three pure
functions of tensors: the critic loss (targets included), the actor loss (APSN's distance included) and,
on policy-delay off-steps, APSN's distance alone. :class:`UpdateFns` holds them, eager or compiled;
everything stateful (sampling, ``backward``, clipping, Adam, the soft update, σ's step, priorities) runs
around them, so seeds, resume and the lockstep contract are the eager path's.

Compilation uses inductor's CPU backend (a C++ compiler; CUDA's for ``device=cuda``), static shapes
(``dynamic=False``: the batch size is fixed per run) and the whole function as one graph
(``fullgraph=True``), whose AOTAutograd backward is compiled too. The first call of each function
compiles it (and its backward at the first ``backward``); :attr:`UpdateFns.compile_seconds` adds those
first calls up. Compiled kernels are cached on disk (inductor's FX graph cache, in
:func:`cache_dir`), so the next training of the same shapes starts in seconds. Without a working C++
compiler, or when compilation fails for any other reason, the functions fall back to eager with one
warning and the training goes on (:attr:`UpdateFns.fallback` says why).

Inside a compiled region the networks use plain ops (:func:`torch.compiler.is_compiling` in
:func:`macph.learner.networks.mlp_forward`): inductor fuses the bias adds, activations, casts and loss
terms itself, which the eager path's hand-written kernels can only do one pair at a time.
"""

from __future__ import annotations

import os
import shutil
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

__all__ = ["UpdateFns", "cache_dir", "compiler_problem"]


def cache_dir() -> Path:
    """Where compiled kernels are cached: ``$TORCHINDUCTOR_CACHE_DIR`` when the user set it, else
    ``~/.cache/macph/inductor`` (persistent, unlike inductor's default under /tmp)."""
    from torch._inductor.runtime.cache_dir_utils import default_cache_dir

    env = os.environ.get("TORCHINDUCTOR_CACHE_DIR")
    if env is None or os.path.abspath(env) == os.path.abspath(default_cache_dir()):
        return _macph_cache_dir()
    return Path(env)


def _use_cache_dir() -> None:
    """Point inductor at :func:`cache_dir` (torch fills the variable with its own default the first time it
    looks, so that value counts as not chosen by the user)."""
    os.environ["TORCHINDUCTOR_CACHE_DIR"] = str(cache_dir())


RECOMPILE_LIMIT = 512
"""Dynamo's per-function graph limit while macph compiles (torch's default is 8). The three functions are
bound methods of a :class:`~macph.learner.learner.Learner`, so every learner made in one process (each job of
``macph reproduce`` or a grid, each test) adds a graph for the same code; past torch's limit the next learner
would fall back to eager halfway through a study."""


def _raise_recompile_limit() -> None:
    import torch._dynamo

    cfg = torch._dynamo.config
    cfg.recompile_limit = max(cfg.recompile_limit, RECOMPILE_LIMIT)
    cfg.accumulated_recompile_limit = max(cfg.accumulated_recompile_limit, 8 * RECOMPILE_LIMIT)


def _macph_cache_dir() -> Path:
    return Path.home() / ".cache" / "macph" / "inductor"


def compiler_problem(device: torch.device) -> str | None:
    """Why this machine cannot compile the update for ``device``, or None when it can (as far as can be
    told before trying): inductor's CPU backend needs a C++ compiler (``$CXX``, ``g++``, ``c++`` or ``clang++``)."""
    if device.type == "cpu":
        cxx = os.environ.get("CXX")
        names = [cxx] if cxx else ["g++", "c++", "clang++"]
        if not any(shutil.which(n) for n in names):
            return f"no C++ compiler found ({' / '.join(names)}): inductor's CPU backend needs one"
    return None


class _Fn:
    """One function, compiled on its first call; eager from then on if compiling fails."""

    def __init__(self, owner: UpdateFns, eager: Callable[..., Any], name: str, compile: bool) -> None:
        self.owner, self.eager, self.name = owner, eager, name
        self.compiled: Callable[..., Any] | None = (
            torch.compile(eager, fullgraph=True, dynamic=False) if compile else None
        )
        self.proven = False
        """The compiled function (and its backward, where it has one) ran once."""

    def _use_compiled(self) -> bool:
        return self.compiled is not None and self.owner.fallback is None

    def __call__(self, *args: Any) -> Any:
        """The function's outputs (no backward)."""
        if not self._use_compiled():
            return self.eager(*args)
        if self.proven:
            return self.compiled(*args)  # type: ignore[misc]
        t = time.perf_counter()
        try:
            out = self.compiled(*args)  # type: ignore[misc]
        except Exception as e:  # noqa: BLE001 - any compiler failure falls back to eager, once, loudly
            self.owner.fail(self.name, e)
            return self.eager(*args)
        self.owner.compile_seconds += time.perf_counter() - t
        self.proven = True
        return out

    def step(self, params: list[torch.Tensor], *args: Any) -> Any:
        """The function's outputs after ``outputs[0].backward()`` into ``params``' (cleared) gradients."""
        for p in params:
            p.grad = None
        if not self._use_compiled() or self.proven:
            out = self(*args)
            out[0].backward()
            return out
        t = time.perf_counter()
        try:  # the first call compiles the forward, its first backward the backward
            out = self.compiled(*args)  # type: ignore[misc]
            out[0].backward()
        except Exception as e:  # noqa: BLE001 - as in __call__; the step is then redone eagerly
            self.owner.fail(self.name, e)
            for p in params:
                p.grad = None
            out = self.eager(*args)
            out[0].backward()
            return out
        self.owner.compile_seconds += time.perf_counter() - t
        self.proven = True
        return out


class UpdateFns:
    """The update's three pure functions, each eager or compiled (see the module docstring).

    ``critic.step(critic_params, critic_params, batch, target_noise)``,
    ``actor.step(actor_params, actor_params, critic_params, batch, u, explore_noise)`` and
    ``distance(actor_params, own_obs, logits, explore_noise)`` call the
    :class:`~macph.learner.learner.Learner` methods ``_critic_loss``, ``_actor_loss`` and ``_distance``;
    ``step`` also runs the backward of the first output into the parameters' cleared gradients.
    """

    def __init__(
        self, critic_loss: Callable, actor_loss: Callable, distance: Callable, compile: bool, device: torch.device
    ) -> None:
        self.compile_seconds = 0.0
        """Wall time of the first (compiling) calls so far, backward passes included."""
        self.fallback: str | None = None
        """Why the update runs eager although ``compile`` was asked for (None: compiled, or not asked)."""
        self.enabled = bool(compile)
        if compile:
            problem = compiler_problem(device)
            if problem is not None:
                self.fail("setup", problem)
            else:
                _use_cache_dir()
                _raise_recompile_limit()
        on = self.enabled and self.fallback is None
        self.critic = _Fn(self, critic_loss, "critic loss", on)
        self.actor = _Fn(self, actor_loss, "actor loss", on)
        self.distance = _Fn(self, distance, "APSN distance", on)

    @property
    def compiled(self) -> bool:
        """Whether the update runs compiled (asked for, and no fallback)."""
        return self.enabled and self.fallback is None

    def fail(self, where: str, why: BaseException | str) -> None:
        """Fall back to eager for good, with one warning."""
        if self.fallback is not None:
            return
        if isinstance(why, BaseException):
            lines = str(why).strip().splitlines()
            why = f"{type(why).__name__}: {lines[0] if lines else ''}"
        self.fallback = f"{where}: {why}"
        warnings.warn(
            f"learner.compile: the update runs eager ({self.fallback}); results are the same, only slower",
            RuntimeWarning,
            stacklevel=4,
        )
