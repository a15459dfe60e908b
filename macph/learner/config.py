"""The learner's configuration: one frozen dataclass of switches and hyperparameters.

Every algorithm (DDPG, MADDPG, MATD3, MAC, MAP, MAH, MACPH) is a value of :class:`LearnerConfig`
(see :mod:`macph.learner.presets`). Defaults are MADDPG's (paper Table 1 and the original code).
Each switch is read in exactly one place:

- ``critic``       -> :func:`macph.learner.learner.make_critic_input` (the critic input builder)
- ``critic_loss``  -> :func:`macph.learner.losses.critic_loss` (the critic loss)
- ``exploration``  -> :func:`macph.learner.exploration.make_exploration` (the exploration module)
- ``twin_critics`` -> :attr:`LearnerConfig.n_critics` (the target takes a min over that many critics,
  the priority a max: both are no-ops for one critic)
- ``target_noise`` -> the target computation (:meth:`macph.learner.learner.Learner.td_target`)
- ``policy_delay`` -> the update schedule (:meth:`macph.learner.learner.Learner.update`)
- ``replay``       -> ``macph.buffers.make_buffer`` (the learner only sees the batches)
- ``share_params`` -> :meth:`LearnerConfig.agent_groups` (how many agent groups own networks, batches
  and priorities per run: N, or 1 when all agents share)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from macph.buffers import ReplayConfig

__all__ = ["ApsnConfig", "LearnerConfig", "ReplayConfig"]


def _default_replay() -> ReplayConfig:
    """The default replay (uniform, MADDPG)."""
    return ReplayConfig()


def _fail(cls: str, name: str, value: Any, rule: str) -> None:
    raise ValueError(f"{cls}.{name} must be {rule}, got {value!r}")


@dataclass(frozen=True)
class ApsnConfig:
    """Adaptive parameter-space noise (paper Section 4.2, Eqs. 11-14; Plappert et al. 2018)."""

    sigma0: float | tuple[float, ...] = 0.2
    """Initial std σ_0 of the Gaussian added to every actor weight and bias (paper's best, Figure 5).
    A list gives one σ_0 per run (as long as ``runs``: Figure 5's grid points as one batched job)."""
    sigma_des: float | tuple[float, ...] = 0.1
    """Desired action-space distance σ_des: σ grows while the RMS distance d ≤ σ_des, else shrinks (Eq. 14).
    A list gives one σ_des per run, as for ``sigma0``."""
    alpha: float = 1.01
    """Adaptation factor α_a > 1: σ ← α_a·σ or σ/α_a once per update (Eq. 14)."""
    sample: bool = True
    """Act with a Gumbel-softmax sample of the perturbed actor, as MADDPG's actor acts (True, the design's
    reading R2 in docs/readings.md), or with its deterministic softmax (False, the first reading; runs
    recorded before this field existed were trained under it)."""
    distance: Literal["softmax", "logits", "sample"] = "softmax"
    """APSN's distance d (Eq. 13, R4): RMS over the batch of the difference of clean and perturbed action
    probabilities (``softmax``, baselines' formula on the policy's output), of their logits (``logits``),
    or of their Gumbel-softmax samples drawn with the same noise (``sample``, the acted actions)."""
    layer_norm: bool = False
    """LayerNorm (no gain or bias) before the activation of every hidden layer of the actor, clean and
    perturbed alike (Plappert et al.'s advice for parameter noise, R6); False = MADDPG's actor."""

    def __post_init__(self) -> None:
        for name in ("sigma0", "sigma_des"):
            value = getattr(self, name)
            if isinstance(value, (tuple, list)):  # one value per run
                if not value or not all(not isinstance(v, bool) and 0 < v < float("inf") for v in value):
                    _fail("ApsnConfig", name, value, "a non-empty list of finite numbers > 0 (one per run)")
            elif isinstance(value, bool) or not 0 < value < float("inf"):
                _fail("ApsnConfig", name, value, "> 0")
        if not 1 < self.alpha < float("inf"):
            _fail("ApsnConfig", "alpha", self.alpha, "> 1 and finite")
        if not isinstance(self.sample, bool):
            _fail("ApsnConfig", "sample", self.sample, "a bool")
        if self.distance not in ("softmax", "logits", "sample"):
            _fail("ApsnConfig", "distance", self.distance, "'softmax', 'logits' or 'sample'")
        if not isinstance(self.layer_norm, bool):
            _fail("ApsnConfig", "layer_norm", self.layer_norm, "a bool")


@dataclass(frozen=True)
class LearnerConfig:
    """Switches and hyperparameters of the one multi-agent off-policy learner (defaults: MADDPG)."""

    lr: float = 0.01
    """Adam learning rate for actors and critics (β 0.9/0.999, ε 1e-8, as TF1's AdamOptimizer)."""
    gamma: float = 0.95
    """Discount γ of the critic target y = r + γ(1 − done)·Q'(o', a') (paper Eq. 5)."""
    tau: float = 0.01
    """Soft target update rate: θ' ← τθ + (1 − τ)θ' (paper Eqs. 18-19; the original's polyak 0.99)."""
    hidden: int = 64
    """Units per hidden layer of every actor and critic MLP."""
    n_layers: int = 2
    """Number of hidden layers (the output layer is linear)."""
    activation: Literal["relu", "tanh"] = "relu"
    """Hidden-layer nonlinearity of every actor and critic MLP: ``relu`` (MADDPG, the paper) or ``tanh``
    (BenchMARL's default MLPs; see docs/speed.md)."""
    batch_size: int = 1024
    """Transitions per minibatch per (run, learning agent), |B|."""
    grad_clip: float = 0.5
    """Gradient-norm clip applied to each parameter tensor of each network separately (the original's
    per-variable ``clip_by_norm``)."""
    actor_reg: float = 1e-3
    """Weight of the actor regulariser mean(logits²) added to the actor loss (the original's p_reg)."""
    critic: Literal["central", "local"] = "central"
    """Critic input: ``central`` = all observations then all actions (MADDPG), ``local`` = own
    observation and own action (independent DDPG learners)."""
    twin_critics: bool = False
    """Two critics per agent, min of the two targets, actor trained on Q1 (MATD3)."""
    policy_delay: int = 1
    """Actor and all target networks are updated on every ``policy_delay``-th critic update (MATD3: 2)."""
    target_noise: float = 0.0
    """Std of the Gaussian added to every component of the target actions (MATD3 smoothing: 0.2; 0 = off)."""
    target_noise_clip: float = 0.5
    """The target smoothing noise is clipped to ±this before it is added."""
    exploration: Literal["gumbel", "param_noise"] = "gumbel"
    """Behaviour policy: ``gumbel`` = Gumbel-softmax sample of the online actor (MADDPG), ``param_noise``
    = adaptive parameter-space noise (APSN): a perturbed copy of the actor acts (``apsn.sample``)."""
    apsn: ApsnConfig = field(default_factory=ApsnConfig)
    """Adaptive parameter-space noise settings (used when ``exploration == "param_noise"``)."""
    critic_loss: Literal["mse", "huber"] = "mse"
    """Critic regression loss, IS-weighted: ``mse`` (paper Eq. 9) or ``huber`` (Eq. 16)."""
    huber_delta: float = 1.0
    """Threshold Δ of the Huber loss (Eq. 15)."""
    share_params: bool = False
    """One actor and one critic per run, shared by all agents (BenchMARL's ``share_policy_params`` and
    ``share_param_critic``), trained on one joint batch per run; the central critic then outputs one Q
    per agent, and the actor loss replaces every agent's action by the policy's. Not part of the paper's
    algorithms (they train N independent networks): for parameter-sharing studies and like-for-like
    speed comparisons (docs/design-choices.md §Parameter sharing)."""
    precision: Literal["fp32", "bf16"] = "fp32"
    """Matmul precision inside :meth:`~macph.learner.learner.Learner.update` (critic, targets, actor loss):
    ``fp32``, or ``bf16`` = bfloat16 inputs with float32 accumulation for the input and hidden layers on the
    CPU's matrix units, everything else float32 (master weights, Adam, targets, TD errors, priorities,
    losses). Acting stays float32. Not yet shown equivalent at the paper's scale: reproductions use fp32."""
    compile: bool = False
    """Run the update's pure tensor arithmetic (targets, critic and actor losses with their backward passes,
    APSN's distance) under ``torch.compile`` (inductor; a C++ compiler on the CPU), which fuses its elementwise
    passes. Random numbers are drawn outside the compiled region, so seeds, resume and lockstep behave as
    eager; results agree with eager to float32 rounding, not bit for bit. Without a compiler it falls back
    to eager with one warning (macph/learner/compiled.py, docs/speed.md)."""
    update_threads: int = 0
    """Torch intra-op threads used inside :meth:`~macph.learner.learner.Learner.update` only (restored
    afterwards); 0 = keep the process's setting (``TrainConfig.threads``). Acting runs tiny ops that are
    fastest on 1 thread while the update's batched matmuls gain from 2 (bench/train_speed.py,
    docs/speed.md). Changes only the wall clock (results agree to floating-point rounding)."""
    replay: ReplayConfig = field(default_factory=_default_replay)
    """Replay buffer (uniform | prioritised | composite), built by ``macph.buffers.make_buffer``."""

    def __post_init__(self) -> None:
        c = "LearnerConfig"
        if not self.lr > 0:
            _fail(c, "lr", self.lr, "> 0")
        if not 0 <= self.gamma < 1:
            _fail(c, "gamma", self.gamma, "in [0, 1)")
        if not 0 < self.tau <= 1:
            _fail(c, "tau", self.tau, "in (0, 1]")
        if not (isinstance(self.hidden, int) and self.hidden > 0):
            _fail(c, "hidden", self.hidden, "a positive int")
        if not (isinstance(self.n_layers, int) and self.n_layers > 0):
            _fail(c, "n_layers", self.n_layers, "a positive int")
        if self.activation not in ("relu", "tanh"):
            _fail(c, "activation", self.activation, "'relu' or 'tanh'")
        if self.precision not in ("fp32", "bf16"):
            _fail(c, "precision", self.precision, "'fp32' or 'bf16'")
        if not isinstance(self.share_params, bool):
            _fail(c, "share_params", self.share_params, "a bool")
        if not isinstance(self.compile, bool):
            _fail(c, "compile", self.compile, "a bool")
        if not (
            isinstance(self.update_threads, int)
            and not isinstance(self.update_threads, bool)
            and self.update_threads >= 0
        ):
            _fail(c, "update_threads", self.update_threads, "an int >= 0")
        if not (isinstance(self.batch_size, int) and self.batch_size > 0):
            _fail(c, "batch_size", self.batch_size, "a positive int")
        if not self.grad_clip > 0:
            _fail(c, "grad_clip", self.grad_clip, "> 0")
        if not self.actor_reg >= 0:
            _fail(c, "actor_reg", self.actor_reg, ">= 0")
        if self.critic not in ("central", "local"):
            _fail(c, "critic", self.critic, "'central' or 'local'")
        if not isinstance(self.twin_critics, bool):
            _fail(c, "twin_critics", self.twin_critics, "a bool")
        if not (isinstance(self.policy_delay, int) and self.policy_delay >= 1):
            _fail(c, "policy_delay", self.policy_delay, "an int >= 1")
        if not self.target_noise >= 0:
            _fail(c, "target_noise", self.target_noise, ">= 0")
        if not self.target_noise_clip >= 0:
            _fail(c, "target_noise_clip", self.target_noise_clip, ">= 0")
        if self.exploration not in ("gumbel", "param_noise"):
            _fail(c, "exploration", self.exploration, "'gumbel' or 'param_noise'")
        if not isinstance(self.apsn, ApsnConfig):
            _fail(c, "apsn", self.apsn, "an ApsnConfig")
        if self.critic_loss not in ("mse", "huber"):
            _fail(c, "critic_loss", self.critic_loss, "'mse' or 'huber'")
        if not self.huber_delta > 0:
            _fail(c, "huber_delta", self.huber_delta, "> 0")
        if not isinstance(self.replay, ReplayConfig):
            _fail(c, "replay", self.replay, "a ReplayConfig")
        if self.replay.kind == "composite":
            recent = self.replay.recent
            if not self.replay.recent_max < self.batch_size:
                raise ValueError(
                    f"LearnerConfig.replay.recent must be < batch_size ({self.batch_size}) for composite "
                    f"replay (the batch is all |T| recent transitions plus |B| - |T| prioritised ones), got {recent!r}"
                )

    def agent_groups(self, n_agents: int) -> int:
        """L, the agent groups per run that own networks, batches and priorities: ``n_agents``, or 1
        with ``share_params`` (the one place that reads that switch)."""
        return 1 if self.share_params else int(n_agents)

    @property
    def n_critics(self) -> int:
        """Critics per agent, C: 2 with ``twin_critics`` else 1 (the one place that reads that switch)."""
        return 2 if self.twin_critics else 1
