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
- ``action``       -> :func:`macph.learner.actions.head_kinds` (softmax or tanh per agent and action slot;
  ``action_noise`` is read by :class:`macph.learner.exploration.GumbelExploration`, on tanh slots only)

The adaptation mechanisms (docs/readings.md, "Adaptation mechanisms"), all off by default:

- ``reset``, ``shrink_perturb``, ``redo`` -> :meth:`macph.learner.learner.Learner._adapt` (run between
  updates, after update ``n_updates``)
- ``ere``               -> :meth:`macph.learner.learner.Learner._sample` (which transitions a batch draws)
- ``critic_layer_norm`` -> :class:`macph.learner.learner.Learner` (``_critic_ln``, set once in ``__init__``)
- ``weight_decay``      -> :meth:`macph.learner.learner.Learner._optimizer` (the optimiser of each network)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from macph.buffers import ReplayConfig

__all__ = [
    "ACTION_HEADS",
    "ActionNoiseConfig",
    "ApsnConfig",
    "EreConfig",
    "LearnerConfig",
    "RedoConfig",
    "ReplayConfig",
    "ResetConfig",
    "ShrinkPerturbConfig",
    "WeightDecayConfig",
]


def _default_replay() -> ReplayConfig:
    """The default replay (uniform, MADDPG)."""
    return ReplayConfig()


def _fail(cls: str, name: str, value: Any, rule: str) -> None:
    raise ValueError(f"{cls}.{name} must be {rule}, got {value!r}")


def _is_int(value: Any, low: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= low


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and value == value  # not NaN


def _check_enabled(cls: str, value: Any) -> None:
    if not isinstance(value, bool):
        _fail(cls, "enabled", value, "a bool")


@dataclass(frozen=True)
class ResetConfig:
    """Periodic resets (Nikishin et al., ICML 2022, "The primacy bias in deep RL"; docs/readings.md M1)."""

    enabled: bool = False
    """Every ``every`` updates, re-initialise every actor, critic and target network of every run (each run
    from its own generator, as a fresh learner draws them), zero both Adam optimisers' state (moments and
    step count) and set APSN's σ back to σ_0; the replay buffer is kept. False = off."""
    every: int = 2000
    """K, updates between resets (the first after update K). 2,000 updates = 2·10⁵ environment steps at one
    update per 100 steps: the source's ``reset_interval`` default (rl_with_resets ``train_dense.py``, SAC,
    counted in environment steps), = 8,000 episodes of 25 steps (docs/readings.md M1 for the change points)."""

    def __post_init__(self) -> None:
        _check_enabled("ResetConfig", self.enabled)
        if not _is_int(self.every, 1):
            _fail("ResetConfig", "every", self.every, "an int >= 1")


@dataclass(frozen=True)
class ShrinkPerturbConfig:
    """Shrink and perturb (Ash & Adams, NeurIPS 2020, "On warm-starting neural network training"; M2)."""

    enabled: bool = False
    """Every ``every`` updates, θ ← λ·θ + σ·θ_fresh for every actor, critic and target parameter, θ_fresh a
    new initialisation drawn as a fresh learner draws it (from each run's own generator), and zero both Adam
    optimisers' state (the source builds a new optimiser after each shrink-perturb). False = off."""
    every: int = 2000
    """K, updates between two shrink-perturbs: the reset's interval (M2: the soft variant at the same cadence)."""
    shrink: float = 0.4
    """λ, the factor on the current parameters (JordanAsh/warm_start ``run.py``: ``--shrink 0.4``)."""
    perturb: float = 0.1
    """σ, the factor on the fresh initialisation (JordanAsh/warm_start ``run.py``: ``--perturb 0.1``)."""

    def __post_init__(self) -> None:
        c = "ShrinkPerturbConfig"
        _check_enabled(c, self.enabled)
        if not _is_int(self.every, 1):
            _fail(c, "every", self.every, "an int >= 1")
        if not (_is_number(self.shrink) and 0 <= self.shrink <= 1):
            _fail(c, "shrink", self.shrink, "in [0, 1]")
        if not (_is_number(self.perturb) and 0 <= self.perturb < float("inf")):
            _fail(c, "perturb", self.perturb, "a finite number >= 0")


@dataclass(frozen=True)
class RedoConfig:
    """ReDo, recycling dormant units (Sokar et al., ICML 2023, "The dormant neuron phenomenon in deep RL"; M3)."""

    enabled: bool = False
    """Every ``every`` updates, per network and per (critic copy, run, agent group): find the hidden units whose
    score (mean |activation| over the update's batch divided by the mean of that over the layer's units) is
    ≤ ``tau``, re-initialise their incoming weights (Glorot uniform, from the run's own generator) and zero
    their bias, zero their outgoing weights, and zero the Adam moments of all of those; target networks are
    left to follow by their soft updates (google/dopamine ``labs/redo``). False = off."""
    every: int = 1000
    """F, updates between two checks (the first after update F): Plasticine's TD3 ``redo_frequency`` (one
    update per environment step there)."""
    tau: float = 0.025
    """τ, the dormancy threshold on the normalised score: Plasticine's TD3 ``redo_tau``."""
    measure_every: int = 0
    """Also measure the dormant fractions (``dormant_actor``, ``dormant_critic`` in the update's statistics,
    TensorBoard ``train/dormant_*``) every this many updates, without recycling; works with ``enabled`` off (a
    diagnostic that changes nothing trained). 0 = only at ReDo's checks."""

    def __post_init__(self) -> None:
        c = "RedoConfig"
        _check_enabled(c, self.enabled)
        if not _is_int(self.every, 1):
            _fail(c, "every", self.every, "an int >= 1")
        if not (_is_number(self.tau) and 0 <= self.tau < float("inf")):
            _fail(c, "tau", self.tau, "a finite number >= 0")
        if not _is_int(self.measure_every, 0):
            _fail(c, "measure_every", self.measure_every, "an int >= 0 (0 = only at the checks)")


@dataclass(frozen=True)
class EreConfig:
    """Emphasising recent experience (ERE; Wang & Ross 2019, "Boosting soft actor-critic: emphasizing recent
    experience without forgetting the past"; M4). Uniform replay only."""

    enabled: bool = False
    """The k-th update of every burst of ``burst`` updates (k = 0, 1, …) draws its batch uniformly from the
    newest c_k = max(⌊N·η^(k·1000/burst)⌋, c_min) transitions of the run (all of them while fewer are stored),
    N = ``replay.capacity``: the first update of a burst sees the whole buffer, the last the newest
    N·η^(1000·(burst−1)/burst) (the authors' code, old data first). False = uniform replay over everything."""
    eta0: float = 0.996
    """η_0, the recency factor at the start of training (the paper; the authors' code ``eta_0=0.996``)."""
    c_min: int = 5000
    """c_min, the smallest window (the paper; the authors' code ``c_min=5000``)."""
    burst: int = 10
    """K, updates per burst: 10 updates = 1,000 environment steps at one update per 100 steps, the span of one
    MuJoCo episode of the paper's bursts (1,000 updates after each 1,000-step episode; M4)."""
    anneal: bool = True
    """η anneals linearly from η_0 at the start to 1 at the end of the training (the paper; the authors'
    ``compute_current_eta``), so the emphasis fades out; False holds η at η_0 (their ``no_eta_anneal``). The
    training's progress is read from the β the training loop passes to every update (β = β_0 + progress·(1 −
    β_0), ``ReplayConfig.beta_at``), so annealing needs ``replay.beta0`` < 1."""

    def __post_init__(self) -> None:
        c = "EreConfig"
        _check_enabled(c, self.enabled)
        if not (_is_number(self.eta0) and 0 < self.eta0 <= 1):
            _fail(c, "eta0", self.eta0, "in (0, 1]")
        if not _is_int(self.c_min, 1):
            _fail(c, "c_min", self.c_min, "an int >= 1")
        if not _is_int(self.burst, 1):
            _fail(c, "burst", self.burst, "an int >= 1")
        if not isinstance(self.anneal, bool):
            _fail(c, "anneal", self.anneal, "a bool")


@dataclass(frozen=True)
class WeightDecayConfig:
    """Weight decay on the actors' and critics' weight matrices, the plasticity control of Lyle et al. (2024,
    "Disentangling the causes of plasticity loss in neural networks") with ``critic_layer_norm`` and
    ``apsn.layer_norm`` (M5)."""

    enabled: bool = False
    """Decay every weight matrix of every actor and critic (not the biases, not the targets, which follow by
    their soft updates). False = off (plain Adam)."""
    coef: float = 0.01
    """The coefficient. ``decoupled``: each Adam step first multiplies every weight by 1 − lr·coef (AdamW), a
    shrink of 1e-4 per update at MADDPG's lr 0.01: an e-folding time of 10,000 updates, longer than a phase of
    the change suite (2,500-5,000 updates) and about one training (7,245-12,245). There is no published MADDPG
    value; 0.01 is also ``torch.optim.AdamW``'s default (M5)."""
    kind: Literal["decoupled", "l2"] = "decoupled"
    """``decoupled`` (AdamW, Loshchilov & Hutter) or ``l2``: coef·θ added to the (clipped) gradient before Adam
    (``torch.optim.Adam(weight_decay=coef)``; google/dopamine's ``add_decayed_weights``)."""

    def __post_init__(self) -> None:
        c = "WeightDecayConfig"
        _check_enabled(c, self.enabled)
        if not (_is_number(self.coef) and 0 <= self.coef < float("inf")):
            _fail(c, "coef", self.coef, "a finite number >= 0")
        if self.kind not in ("decoupled", "l2"):
            _fail(c, "kind", self.kind, "'decoupled' or 'l2'")


ACTION_HEADS = ("auto", "softmax", "tanh")
"""Values of ``LearnerConfig.action`` (one for every head; a list gives softmax or tanh per head)."""


@dataclass(frozen=True)
class ActionNoiseConfig:
    """Gaussian action noise of a tanh head's behaviour policy (DDPG/TD3/MATD3's exploration;
    docs/readings.md, "Continuous actions")."""

    sigma: float = 0.1
    """σ, the std of the Gaussian added to every tanh action component, in units of its half-range
    (high − low)/2, so in the env's units for a ``Box(-1, 1)`` (TD3's ``expl_noise`` 0.1 times ``max_action``,
    sfujim/TD3 ``main.py``); the noisy action is then clipped to the box."""
    sigma_end: float | None = None
    """σ at the end of the decay (linear in acting steps, as TorchRL's ``AdditiveGaussianModule``, BenchMARL's
    exploration); None = no decay (σ throughout, TD3)."""
    decay_steps: int = 0
    """Acting steps (lockstep env steps of every world) over which σ goes linearly from ``sigma`` to
    ``sigma_end`` and stays there; 0 = no decay. BenchMARL decays from 0.8 to 0.01 over a third of its frames."""

    def __post_init__(self) -> None:
        c = "ActionNoiseConfig"
        if not (_is_number(self.sigma) and 0 <= self.sigma < float("inf")):
            _fail(c, "sigma", self.sigma, "a finite number >= 0")
        if self.sigma_end is not None and not (_is_number(self.sigma_end) and 0 <= self.sigma_end < float("inf")):
            _fail(c, "sigma_end", self.sigma_end, "a finite number >= 0, or null (no decay)")
        if not _is_int(self.decay_steps, 0):
            _fail(c, "decay_steps", self.decay_steps, "an int >= 0 (0 = no decay)")
        if (self.sigma_end is None) != (self.decay_steps == 0):
            raise ValueError(
                "ActionNoiseConfig: a decay needs both sigma_end and decay_steps > 0 (got sigma_end="
                f"{self.sigma_end!r}, decay_steps={self.decay_steps!r}); give both, or neither"
            )

    def sigma_at(self, step: int) -> float:
        """σ after ``step`` acting steps: linear from ``sigma`` to ``sigma_end`` over ``decay_steps``, then flat."""
        if self.sigma_end is None or self.decay_steps == 0:
            return float(self.sigma)
        if step >= self.decay_steps:
            return float(self.sigma_end)
        return float(self.sigma + (self.sigma_end - self.sigma) * max(0, int(step)) / self.decay_steps)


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
    """Behaviour policy: ``gumbel`` = action-space noise on the online actor: a Gumbel-softmax sample on softmax
    heads (MADDPG), clipped Gaussian noise (``action_noise``) on tanh heads (DDPG/TD3); ``param_noise`` =
    adaptive parameter-space noise (APSN): a perturbed copy of the actor acts (``apsn.sample``; a tanh head
    acts with the perturbed actor's tanh, without action noise)."""
    action: str | tuple[str, ...] = "auto"
    """The actor's output per action head: ``softmax`` (a point on the head's simplex: MADDPG's soft actions),
    ``tanh`` (a deterministic ``low + (high − low)·(tanh(z) + 1)/2`` per component, the box's every point
    reachable: DDPG/TD3's actor), or ``auto`` (tanh for an env's Box actions, softmax for Discrete ones and for
    the built-in worlds). A list gives one per head (the built-in communication world: ``[tanh, softmax]``, a
    continuous move and a categorical say). With tanh the built-in worlds take MPE's continuous actions
    (five components in [0, 1], mpe2's ``continuous_actions=True``)."""
    action_noise: ActionNoiseConfig = field(default_factory=ActionNoiseConfig)
    """Gaussian exploration noise of tanh heads (with ``exploration="gumbel"``)."""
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
    reset: ResetConfig = field(default_factory=ResetConfig)
    """Periodic resets (Nikishin et al. 2022; off by default)."""
    shrink_perturb: ShrinkPerturbConfig = field(default_factory=ShrinkPerturbConfig)
    """Shrink and perturb (Ash & Adams 2020; off by default; not with ``reset``)."""
    redo: RedoConfig = field(default_factory=RedoConfig)
    """ReDo's recycling of dormant units and the dormant-fraction diagnostic (Sokar et al. 2023; off by default)."""
    ere: EreConfig = field(default_factory=EreConfig)
    """Emphasising recent experience in the batches (Wang & Ross 2019; off by default; uniform replay only)."""
    critic_layer_norm: bool = False
    """LayerNorm (no gain or bias) before the activation of every hidden layer of every critic and target
    critic, as ``apsn.layer_norm`` does for the actors (Lyle et al. 2024's plasticity control with
    ``weight_decay``); False = MADDPG's critic. The normalised layers run in float32 with ``precision=bf16``."""
    weight_decay: WeightDecayConfig = field(default_factory=WeightDecayConfig)
    """Weight decay of the actors' and critics' weights (off by default)."""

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
        heads = (self.action,) if isinstance(self.action, str) else self.action
        if isinstance(self.action, str):
            if self.action not in ACTION_HEADS:
                _fail(c, "action", self.action, "'auto', 'softmax', 'tanh' or a list of softmax/tanh per head")
        elif not isinstance(heads, tuple) or not heads or any(h not in ("softmax", "tanh") for h in heads):
            _fail(c, "action", self.action, "'auto', 'softmax', 'tanh' or a list of softmax/tanh per head")
        if not isinstance(self.action_noise, ActionNoiseConfig):
            _fail(c, "action_noise", self.action_noise, "an ActionNoiseConfig")
        if self.critic_loss not in ("mse", "huber"):
            _fail(c, "critic_loss", self.critic_loss, "'mse' or 'huber'")
        if not self.huber_delta > 0:
            _fail(c, "huber_delta", self.huber_delta, "> 0")
        if not isinstance(self.replay, ReplayConfig):
            _fail(c, "replay", self.replay, "a ReplayConfig")
        for name, cls in (
            ("reset", ResetConfig),
            ("shrink_perturb", ShrinkPerturbConfig),
            ("redo", RedoConfig),
            ("ere", EreConfig),
            ("weight_decay", WeightDecayConfig),
        ):
            if not isinstance(getattr(self, name), cls):
                _fail(c, name, getattr(self, name), f"a {cls.__name__}")
        if not isinstance(self.critic_layer_norm, bool):
            _fail(c, "critic_layer_norm", self.critic_layer_norm, "a bool")
        if self.reset.enabled and self.shrink_perturb.enabled:
            raise ValueError(
                "LearnerConfig.reset and LearnerConfig.shrink_perturb are both enabled: both re-initialise the "
                "networks (a reset is a shrink-perturb with shrink 0 and perturb 1); enable one"
            )
        if self.ere.enabled and self.replay.kind != "uniform":
            raise ValueError(
                f"LearnerConfig.ere needs replay.kind='uniform', got {self.replay.kind!r}: ERE draws each batch "
                "uniformly from a recent window, and its combination with prioritised or composite (CERB) replay "
                "is not implemented (switch ere off, or use a uniform-replay preset such as maddpg, map, mah)"
            )
        if self.ere.enabled and self.ere.c_min >= self.replay.capacity:
            raise ValueError(
                f"LearnerConfig.ere.c_min ({self.ere.c_min:,}) must be < replay.capacity "
                f"({self.replay.capacity:,}): every window c_k = max(N*eta^..., c_min) would then be the whole buffer, "
                f"plain uniform replay; lower learner.ere.c_min or raise learner.replay.capacity"
            )
        if self.ere.enabled and self.ere.anneal and not self.replay.beta0 < 1:
            raise ValueError(
                f"LearnerConfig.ere.anneal reads the training's progress from the annealed beta, which needs "
                f"replay.beta0 < 1, got {self.replay.beta0!r} (or set ere.anneal=false)"
            )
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
