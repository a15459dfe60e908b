"""The one batched multi-agent off-policy learner: all N agents of all R runs in one update.

Layouts (R runs, N agents, B batch, C critics per agent; groups are row-major):

- actor groups ``(r, i)``: ``G_a = R·N``; critic groups ``(c, r, i)``: ``G_c = C·R·N``.
- a batch (:class:`macph.buffers.batch.Batch`) is ``[R, N_i, B, N_j, ...]``: learning agent i's own
  B transitions, each with every agent j's observation/action.

One :meth:`Learner.update` (paper Algorithm 1, one iteration for every agent):

1. ``batch = buffer.sample(B, beta)``;
2. critic target ``y = r + γ(1 − done)·min_c Q'_c(o', a')`` (Eq. 5; min over twin critics for MATD3),
   ``a'_j`` a Gumbel-softmax sample of target actor j at ``o'_j`` for every learning agent's batch,
   optionally plus clipped Gaussian smoothing noise (MATD3);
3. critic step on the IS-weighted loss (Eq. 9 MSE or Eq. 16 Huber), per-group per-tensor gradient clip,
   Adam;
4. on updates 0, d, 2d, … (d = ``policy_delay``; MATD3's code trains the actor when
   ``train_step % 200 == 0``, and its first update, at step 25,600, is one of those): actor step on ``−mean Q_1(o, a with a_i = fresh Gumbel sample of
   actor i) + actor_reg·mean(logits²)`` (the gradient of Eq. 17 through the soft sample) with the
   critic parameters detached, same clip, Adam; then soft target updates (Eqs. 18-19) of all targets;
5. exploration adaptation (APSN, Eqs. 13-14) on each agent's own observations in the batch, with the
   actor as it was before this update's actor step (its clean logits are shared with the actor loss);
6. ``buffer.update_priorities(indices, |δ|)`` (Eq. 6; twin critics: max of the two |δ|);
7. the adaptation mechanisms due after this update (docs/readings.md, "Adaptation mechanisms"; all off by default: ReDo, shrink-and-perturb,
   resets; :meth:`Learner._adapt`), in place, between updates. ERE changes step 1 (:meth:`Learner._sample`),
   the critic's LayerNorm the critic forward passes, weight decay the optimisers.

Differences from the original (sequential, per-agent TF1) code, all deliberate:

- All agents of a run are updated *simultaneously* from the same parameters. The original updates agent
  0, then agent 1, ... in one ``train_step``, so agent 1's target actions already see agent 0's just
  soft-updated target actor. With τ = 0.01 the difference is one 1 %-step of one target, once per
  update; batching removes N sequential passes.
- Within an agent the order is the original's: the critic is stepped first and the actor loss uses the
  *updated* critic.
- Noise (Gumbel, APSN, target smoothing) comes from one learner generator, drawn in tensors that
  include the run axis: runs get independent draws, but run r's stream depends on R (its initial
  networks do not: they come from a per-run generator).
- Adam's ε is placed as in PyTorch (``m̂ / (sqrt(v̂) + ε)``), TF1 adds ε to ``sqrt(v)`` before the bias
  correction; with ε = 1e-8 this is immaterial.

Parameter sharing (``LearnerConfig.share_params``, not one of the paper's algorithms): every run owns
one actor and one critic for all its agents (L = 1 agent group instead of N), trained on one joint
batch per run (the buffer's ``groups = 1``). Actor rows are the run's ``(b, j)`` observations, the
central critic takes the joint ``(o, a)`` once and outputs one Q per agent (agent j's Q regresses on
agent j's reward), the actor loss replaces *every* agent's action by a fresh sample of the shared
policy (BenchMARL/TorchRL's multi-agent DDPG loss), and each shared network's loss is the mean of the
agents' losses. With ``critic="local"`` the shared critic sees ``[o_j, a_j]`` rows (parameter-shared
independent DDPG).

Threads: the update uses torch's intra-op threads for its matmuls. On a machine whose cores are
also busy with other processes, ``torch.set_num_threads(1)`` is usually faster: a descheduled OpenMP
thread stalls every parallel op (see ``bench/update_speed.py --threads``).
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np
import torch
from torch import Tensor

from macph.buffers.batch import Batch
from macph.learner.actions import action_layout, head_kinds, smooth_target, to_actions
from macph.learner.adaptation import (
    STREAM_REDO,
    STREAM_RESET,
    STREAM_RESPONSE,
    STREAM_SHRINK_PERTURB,
    dormant_fraction,
    dormant_units,
    ere_eta,
    ere_window,
    event_generators,
    hidden_activations,
    recycle_,
    shrink_perturb_,
    zero_optimizer_state_,
)
from macph.learner.compiled import UpdateFns
from macph.learner.config import LearnerConfig
from macph.learner.exploration import ParamNoiseExploration, make_exploration
from macph.learner.losses import critic_loss
from macph.learner.networks import derived_seed, init_mlp, layer_sizes, mlp_forward, run_generators
from macph.learner.per_run import OWN_STEPS, fresh_adam_rows_, group_rows, put_rows, take_rows
from macph.spec import EnvSpec

__all__ = [
    "Learner",
    "PAD_LOGIT",
    "action_mask",
    "make_critic_input",
    "clip_grad_norm_per_group_",
    "CentralCriticInput",
    "LocalCriticInput",
    "SharedCriticInput",
]


class SamplingBuffer(Protocol):
    """What the learner needs of a replay buffer (``macph.buffers.ReplayBuffer`` satisfies it)."""

    def sample(self, batch_size: int, beta: float) -> Batch: ...

    def update_priorities(self, indices: Any, td_abs: Any, runs: Any = None) -> None: ...


Policy = Callable[[Tensor], Tensor]
"""Maps actor-layout observations ``[R·N, rows, obs_dim]`` to actions ``[R·N, rows, act_dim]``."""


_NETWORKS = ("actor", "critic", "actor_target", "critic_target")
"""The learner's four stacked networks, in the order :meth:`Learner._init_networks` draws them."""
_MOMENTS = ("exp_avg", "exp_avg_sq")
"""Adam's per-element state (its step count is one per tensor, shared by the runs)."""


def _own(x: Tensor) -> Tensor:
    """Each learning agent's own slice of a batch tensor: ``[R, N_i, B, N_j, d] -> [R·N, B, d]`` (j = i)."""
    R, N, B, _, d = x.shape
    return torch.diagonal(x, dim1=1, dim2=3).permute(0, 3, 1, 2).reshape(R * N, B, d)


class CentralCriticInput:
    """MADDPG's centralised critic input: ``[o_0, …, o_{N−1}, a_0, …, a_{N−1}]`` (all obs, then all acts)."""

    out_dim = 1
    """Q values per critic: one (the learning agent's)."""

    def __init__(self, n_agents: int, obs_dim: int, act_dim: int) -> None:
        self.N, self.od, self.ad = n_agents, obs_dim, act_dim
        self.in_dim = n_agents * (obs_dim + act_dim)
        # eye[0, i, 0, j, 0] = (i == j): selects the learning agent's own action slot.
        self._eye = torch.eye(n_agents, dtype=torch.bool).reshape(1, n_agents, 1, n_agents, 1)

    actor_obs = staticmethod(_own)
    """Actor rows of a batch: each learning agent's own observations ``[R·N, B, od]``."""

    @staticmethod
    def q_layout(q: Tensor, C: int, R: int, N: int, B: int) -> Tensor:
        """Critic output ``[C·R·N, B, 1] -> [C, R, N, B]``."""
        return q.reshape(C, R, N, B)

    def critic_input(self, obs: Tensor, act: Tensor) -> tuple[Tensor, Tensor]:
        """``obs [R, N, B, N, od]``, ``act [R, N, B, N, ad] -> ([R·N, B, N·od], [R·N, B, N·ad])``.

        The two parts are the halves of the concatenated input ``[o_0..o_{N−1}, a_0..a_{N−1}]``;
        :func:`~macph.learner.networks.mlp_forward` multiplies them by the matching rows of the first
        layer, so the concatenation is never materialised (for contiguous batches both are views).
        """
        R, N, B = obs.shape[:3]
        return obs.reshape(R * N, B, N * self.od), act.reshape(R * N, B, N * self.ad)

    def target_input(self, next_obs: Tensor, policy: Policy) -> tuple[Tensor, Tensor]:
        """Critic input at ``(o', a')`` with ``a'_j = policy_j(o'_j)`` for every agent j of every batch.

        All target actors run in one batched pass: groups ``(r, j)``, rows = the N_i·B next
        observations of agent j found in every learning agent i's batch.
        """
        R, N, B, _, od = next_obs.shape
        x = next_obs.permute(0, 3, 1, 2, 4).reshape(R * N, N * B, od)  # [(r, j), (i, b), od]
        a = policy(x).reshape(R, N, N, B, self.ad).permute(0, 2, 3, 1, 4)  # -> [r, i, b, j, ad]
        return self.critic_input(next_obs, a)

    def actor_input(self, obs: Tensor, act: Tensor, own_act: Tensor) -> tuple[Tensor, Tensor]:
        """Critic input with agent i's replayed action replaced by ``own_act [R·N, B, ad]`` in batch i."""
        R, N, B = obs.shape[:3]
        mixed = torch.where(self._eye.to(act.device), own_act.reshape(R, N, B, 1, self.ad), act)
        return self.critic_input(obs, mixed)


class LocalCriticInput:
    """Independent DDPG learners: agent i's critic sees only ``[o_i, a_i]``."""

    out_dim = 1
    """Q values per critic: one (the learning agent's)."""
    actor_obs = staticmethod(_own)
    """Actor rows of a batch: each learning agent's own observations ``[R·N, B, od]``."""
    q_layout = staticmethod(CentralCriticInput.q_layout)

    def __init__(self, n_agents: int, obs_dim: int, act_dim: int) -> None:
        self.N, self.od, self.ad = n_agents, obs_dim, act_dim
        self.in_dim = obs_dim + act_dim

    def critic_input(self, obs: Tensor, act: Tensor) -> tuple[Tensor, Tensor]:
        """``obs [R, N, B, N, od]``, ``act [R, N, B, N, ad] -> ([R·N, B, od], [R·N, B, ad])`` (own slices)."""
        return _own(obs), _own(act)

    def target_input(self, next_obs: Tensor, policy: Policy) -> tuple[Tensor, Tensor]:
        """``[o'_i, a'_i]`` with ``a'_i = policy_i(o'_i)``: only each agent's own target actor is needed."""
        o = _own(next_obs)
        return o, policy(o)

    def actor_input(self, obs: Tensor, act: Tensor, own_act: Tensor) -> tuple[Tensor, Tensor]:
        """``[o_i, own_act_i]``."""
        return _own(obs), own_act


class SharedCriticInput:
    """One network per run shared by its agents, on the run's one joint batch (``share_params``).

    The batch's learning-agent axis is a broadcast of one draw (``groups = 1``), so ``x[:, 0]`` is the
    run's batch ``[R, B, N, d]``. Actor rows are ``(b, j)``: ``[R, B·N, od]``, a view. Central: the
    critic reads ``[o_0..o_{N−1}, a_0..a_{N−1}]`` once per transition and outputs N values (agent j's
    Q); local: it reads ``[o_j, a_j]`` rows and outputs one.
    """

    def __init__(self, n_agents: int, obs_dim: int, act_dim: int, central: bool) -> None:
        self.N, self.od, self.ad, self.central = n_agents, obs_dim, act_dim, central
        self.in_dim = n_agents * (obs_dim + act_dim) if central else obs_dim + act_dim
        self.out_dim = n_agents if central else 1

    @staticmethod
    def actor_obs(obs: Tensor) -> Tensor:
        """``[R, N, B, N, od] -> [R, B·N, od]``: every agent's observation of the run's batch, rows (b, j)."""
        R, _, B, N, od = obs.shape
        return obs[:, 0].reshape(R, B * N, od)

    @staticmethod
    def q_layout(q: Tensor, C: int, R: int, N: int, B: int) -> Tensor:
        """Critic output (``[C·R, B, N]`` central, ``[C·R, B·N, 1]`` local) ``-> [C, R, N, B]`` (a view)."""
        return q.reshape(C, R, B, N).transpose(2, 3)

    def _rows(self, x: Tensor) -> Tensor:
        R, _, B, N, d = x.shape
        return x[:, 0].reshape(R, B, N * d) if self.central else x[:, 0].reshape(R, B * N, d)

    def _acts(self, a: Tensor, B: int) -> Tensor:
        """Policy actions in actor rows ``[R, B·N, ad]`` to the critic's action part."""
        return a.reshape(a.shape[0], B, self.N * self.ad) if self.central else a

    def critic_input(self, obs: Tensor, act: Tensor) -> tuple[Tensor, Tensor]:
        """The run's joint batch as the shared critic's input parts."""
        return self._rows(obs), self._rows(act)

    def target_input(self, next_obs: Tensor, policy: Policy) -> tuple[Tensor, Tensor]:
        """Critic input at ``(o', a')``, ``a'_j`` = the shared target actor at ``o'_j``, one pass per run."""
        return self._rows(next_obs), self._acts(policy(self.actor_obs(next_obs)), next_obs.shape[2])

    def actor_input(self, obs: Tensor, act: Tensor, own_act: Tensor) -> tuple[Tensor, Tensor]:
        """Critic input with *every* agent's action replaced by the policy's ``own_act [R, B·N, ad]``."""
        return self._rows(obs), self._acts(own_act, obs.shape[2])


def make_critic_input(cfg: LearnerConfig, spec: EnvSpec) -> CentralCriticInput | LocalCriticInput | SharedCriticInput:
    """The critic input builder chosen by ``cfg.critic`` (the only place that reads that switch)."""
    if cfg.critic not in ("central", "local"):
        raise ValueError(f"LearnerConfig.critic must be 'central' or 'local', got {cfg.critic!r}")
    if cfg.agent_groups(spec.n_agents) == 1 and spec.n_agents > 1:
        return SharedCriticInput(spec.n_agents, spec.obs_dim, spec.act_dim, central=cfg.critic == "central")
    if cfg.critic == "central":
        return CentralCriticInput(spec.n_agents, spec.obs_dim, spec.act_dim)
    if cfg.critic == "local":
        return LocalCriticInput(spec.n_agents, spec.obs_dim, spec.act_dim)
    raise ValueError(f"LearnerConfig.critic must be 'central' or 'local', got {cfg.critic!r}")


@torch.no_grad()
def clip_grad_norm_per_group_(params: Sequence[Tensor], max_norm: float) -> None:
    """Clip each group's slice of each gradient tensor to L2 norm ``max_norm``, independently, in place.

    ``g[k] ← g[k] · max_norm / max(‖g[k]‖, max_norm)`` for every group k of every tensor: TF's
    ``clip_by_norm`` per variable, as the original clips each variable's gradient and every (run, agent)
    owns its own variables. Groups of one tensor never influence each other.
    """
    grads = [p.grad for p in params if p.grad is not None]
    if not grads:
        return
    G = grads[0].shape[0]
    if any(g.shape[0] != G or g.dim() != grads[0].dim() for g in grads):  # mixed layouts: one by one
        for g in grads:
            norm = torch.linalg.vector_norm(g.reshape(g.shape[0], -1), dim=1)
            g.mul_((max_norm / norm.clamp_(min=max_norm)).reshape((-1,) + (1,) * (g.dim() - 1)))
        return
    # the same arithmetic in a few batched calls: norms [T, G], one scale op, one foreach multiply
    norms = torch.stack([torch.linalg.vector_norm(g.reshape(G, -1), dim=1) for g in grads])
    scale = (max_norm / norms.clamp_(min=max_norm)).reshape(len(grads), G, *(1,) * (grads[0].dim() - 1))
    torch._foreach_mul_(grads, list(scale.unbind(0)))


def _to_device(b: Batch, device: torch.device) -> Batch:
    """The batch on ``device`` (the buffer's host tensors, through pinned memory for CUDA); the batch
    itself on the CPU."""
    if device.type == "cpu":
        return b
    pin = device.type == "cuda"

    def move(t: Tensor) -> Tensor:
        return (t.pin_memory() if pin else t).to(device, non_blocking=pin)

    return Batch(*(move(getattr(b, f.name)) for f in dataclasses.fields(b)))


def _to_host(x: Any) -> Any:
    """``x`` (nested dicts, lists and tuples of tensors) with every tensor on the CPU (checkpoints load anywhere)."""
    if isinstance(x, Tensor):
        return x.cpu()
    if isinstance(x, dict):
        return {k: _to_host(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(_to_host(v) for v in x)
    return x


PAD_LOGIT = -1e4
"""Output bias of a padded action slot (``EnvSpec.act_mask``), whose weights are 0: its softmax (and
Gumbel-softmax) probability is exactly 0 in float32, so is its gradient, and Adam never moves it."""


def action_mask(spec: EnvSpec, num_runs: int, groups: int) -> Tensor | None:
    """Actor-group layout of ``spec.act_mask``: bool ``[R·L, 1, act_dim]`` (True = real slot), or None
    when every slot is real. A shared actor (L = 1) needs the same mask for every agent."""
    if spec.act_mask is None or all(all(row) for row in spec.act_mask):
        return None
    rows = torch.tensor(spec.act_mask, dtype=torch.bool)  # [N, ad]
    if groups == 1 and spec.n_agents > 1:
        if not bool((rows == rows[0]).all()):
            raise ValueError(
                "share_params: the agents' action sizes differ (padded slots "
                f"{[[k for k, real in enumerate(r) if not real] for r in spec.act_mask]}), so one shared actor "
                "cannot serve them; train without learner.share_params"
            )
        rows = rows[:1]
    elif groups != spec.n_agents:
        raise ValueError(f"action_mask: {groups} agent groups for {spec.n_agents} agents")
    return rows.unsqueeze(1).repeat(num_runs, 1, 1)  # groups (r, l), row-major


class Learner:
    """MADDPG-family learner for R independent runs × N agents, batched (see the module docstring).

    Parameters
    ----------
    cfg : the switches and hyperparameters (:func:`macph.learner.make_preset`).
    spec : environment sizes (N, obs_dim, action heads).
    num_runs : R, the number of independent runs trained in lockstep.
    seed : base seed. Run r's initial networks come from its own generator derived from ``(seed, r)``
        (so they do not depend on R). Noise drawn during acting and updating (Gumbel, APSN, target
        smoothing) comes from one learner generator in tensors that include the run axis: runs get
        different, independent draws, but a run's stream depends on R.

    Runs share nothing but the clock: separate parameters, Adam moments (elementwise), noise scales,
    gradient clipping (per group) and losses (summed over groups, so each group's gradient is its own).
    """

    def __init__(
        self, cfg: LearnerConfig, spec: EnvSpec, num_runs: int, seed: int, device: str | torch.device = "cpu"
    ) -> None:
        if num_runs < 1:
            raise ValueError(f"num_runs must be >= 1, got {num_runs}")
        self.cfg, self.spec = cfg, spec
        self.R, self.N = int(num_runs), spec.n_agents
        self.L = cfg.agent_groups(self.N)  # agent groups that own networks: N, or 1 when shared
        self.od, self.ad, self.heads = spec.obs_dim, spec.act_dim, tuple(spec.act_heads)
        self.C = cfg.n_critics
        self._mm = torch.bfloat16 if cfg.precision == "bf16" else None  # the one place precision is read
        self.seed = int(seed)
        self.device = torch.device(device)
        """Where networks, optimiser state, noise and batches live (replay stays in host memory)."""
        self.ci = make_critic_input(cfg, spec)
        self._critic_ln = cfg.critic_layer_norm  # the one place the critic's LayerNorm switch is read

        self._a_sizes = layer_sizes(self.od, self.ad, cfg.hidden, cfg.n_layers)
        self._c_sizes = layer_sizes(self.ci.in_dim, self.ci.out_dim, cfg.hidden, cfg.n_layers)
        # Padded action slots (a third-party env's agents with fewer actions than the largest): output
        # weights 0 and bias PAD_LOGIT give them probability exactly 0, and exactly 0 gradient, forever.
        self._act_mask = action_mask(spec, self.R, self.L)  # bool [R·L, 1, ad] or None
        if self._act_mask is not None:
            self._act_mask = self._act_mask.to(self.device)
            self._real = self._act_mask.to(torch.float32)  # [R·L, 1, ad]
            self._real_count = self._real.sum(dim=(1, 2))  # real slots per group [R·L]
        # The action heads (cfg.action, read in head_kinds only): softmax or tanh per agent and slot; None = every
        # slot a softmax slot in [0, 1] (the built-in worlds' soft actions: the arithmetic of before tanh heads)
        self.head_kinds = head_kinds(cfg.action, spec)
        self._layout = action_layout(self.head_kinds, spec, self.R, self.L, self.device)
        self.actor, self.critic, self.actor_target, self.critic_target = self._init_networks(
            run_generators(self.seed, self.R, stream=0)
        )
        for p in self.actor + self.critic:
            p.requires_grad_(True)
        # Views sharing the actor's storage, without autograd: the optimiser and load_state_dict
        # update the parameters in place, so these always show the current actor.
        self._actor_view = [p.detach() for p in self.actor]

        # Adam is elementwise, so one optimiser over the stacked tensors keeps every group's moments
        # separate. The fused CPU kernel is ~2.5x faster than foreach on these tensors.
        self.opt_actor = self._optimizer(self.actor)
        self.opt_critic = self._optimizer(self.critic)

        self.gen = torch.Generator(device=self.device)
        self.gen.manual_seed(derived_seed(self.seed, 1 << 20))
        self.exploration = make_exploration(
            cfg, self.heads, self.R, self.L, self.gen, self.actor, self._act_mask, self._layout
        )
        self._fns = UpdateFns(self._critic_loss, self._actor_loss, self._distance, cfg.compile, self.device)
        """The update's pure arithmetic, eager or compiled (``cfg.compile``, read only here)."""
        self.n_updates = 0
        self.n_actor_updates = 0
        self._last_actor_loss = torch.zeros(self.R, self.N, device=self.device)
        self._ere_window: int | None = None
        """ERE's window c_k of the latest batch (None without ERE)."""
        self._own_steps = {
            "actor": torch.full((self.R,), -1, dtype=torch.int64),
            "critic": torch.full((self.R,), -1, dtype=torch.int64),
        }
        """Per run, the Adam steps taken since its network was drawn anew (:meth:`reinitialise_runs`), or -1: the
        run steps with the shared count (:mod:`macph.learner.per_run`)."""

    def _init_networks(self, gens: Sequence[torch.Generator]) -> tuple[list[Tensor], ...]:
        """Actors, critics, target actors and target critics as a fresh learner draws them: in that order from
        the per-run generators ``gens`` (run r's slices from ``gens[r]``), on the learner's device, padded action
        slots set. Targets are initialised randomly and independently (no hard copy), as the original MADDPG."""
        nets = (
            init_mlp(self._a_sizes, (1, self.R, self.L), gens),
            init_mlp(self._c_sizes, (self.C, self.R, self.L), gens),
            init_mlp(self._a_sizes, (1, self.R, self.L), gens),
            init_mlp(self._c_sizes, (self.C, self.R, self.L), gens),
        )
        # drawn on the CPU (the same initial networks on every device), then moved; a no-op on the CPU
        out = tuple([t.to(self.device) for t in net] for net in nets)
        self._pad_(out[0], out[2])
        return out

    @torch.no_grad()
    def _pad_(self, *actors: list[Tensor]) -> None:
        """Set the padded action slots of actor parameter lists: output weights 0, output bias PAD_LOGIT."""
        if self._act_mask is None:
            return
        pad = ~self._act_mask
        for net in actors:
            net[-2].masked_fill_(pad, 0.0)
            net[-1].masked_fill_(pad, PAD_LOGIT)

    def _optimizer(self, params: list[Tensor]) -> torch.optim.Optimizer:
        """Adam over one network's stacked parameters (β 0.9/0.999, ε 1e-8), with ``weight_decay`` (read here
        only) on its weight matrices: AdamW's decoupled decay, or L2 added to the gradient."""
        cfg, wd = self.cfg, self.cfg.weight_decay
        adam: dict[str, Any] = dict(lr=cfg.lr, betas=(0.9, 0.999), eps=1e-8)
        groups: Any = params
        cls: type[torch.optim.Adam] | type[torch.optim.AdamW] = torch.optim.Adam
        if wd.enabled:
            groups = [
                {"params": params[0::2], "weight_decay": wd.coef},  # weights
                {"params": params[1::2], "weight_decay": 0.0},  # biases (PAD_LOGIT slots among them)
            ]
            cls = torch.optim.AdamW if wd.kind == "decoupled" else torch.optim.Adam
        try:
            return cls(groups, fused=True, **adam)
        except (RuntimeError, ValueError):  # pragma: no cover - a device without a fused kernel
            return cls(groups, foreach=True, **adam)

    # ------------------------------------------------------------------ acting

    def act(self, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        """Actions of every agent of every run: ``obs [R, *E, N, obs_dim] -> [R, *E, N, act_dim]``.

        ``explore=True``: the behaviour policy (Gumbel-softmax sample and clipped Gaussian noise on tanh heads,
        or the APSN-perturbed actor); ``explore=False``: the clean actor's per-head softmax and tanh actions (greedy).
        ``*E`` are any extra axes (e.g. worlds per run). float32 numpy in and out.
        """
        if isinstance(obs, np.ndarray) and obs.dtype == np.float32 and obs.flags.writeable:
            o = torch.from_numpy(obs)  # no copy
        else:
            o = torch.tensor(np.asarray(obs, dtype=np.float32))
        o = o.to(self.device)  # a no-op on the CPU
        R, N, od = o.shape[0], o.shape[-2], o.shape[-1]
        if o.dim() < 3 or R != self.R or N != self.N or od != self.od:
            raise ValueError(f"act: obs shape {tuple(o.shape)} does not match [R={self.R}, *E, N={self.N}, {self.od}]")
        lead = o.shape[1:-2]
        E = int(np.prod(lead)) if lead else 1
        # Acting runs every env step: detached parameter views (kept in sync by in-place updates)
        # need no autograd context, and one world per run needs no transposes. Actor groups are
        # (r, agent group); a shared actor's rows are its run's (agent, world) pairs.
        L = self.L
        x = (
            o.reshape(R * L, N // L, od)
            if E == 1
            else o.reshape(R, E, N, od).transpose(1, 2).reshape(R * L, N // L * E, od)
        )
        if explore:
            a = self.exploration.act(self._actor_view, x)
        else:
            a = to_actions(
                mlp_forward(self._actor_view, x, self.cfg.activation, self.cfg.apsn.layer_norm),
                self.heads,
                self._layout,
            )
        if E == 1:
            return a.reshape(R, *lead, N, self.ad).cpu().numpy()
        return a.reshape(R, N, E, self.ad).transpose(1, 2).reshape(R, *lead, N, self.ad).contiguous().cpu().numpy()

    def reset_noise(self) -> None:
        """Call at every episode start: APSN resamples its behaviour perturbation (no-op for Gumbel)."""
        self.exploration.reset_noise(self.actor)

    # ------------------------------------------------------------------ pieces of the update

    def _critic_forward(self, params: Sequence[Tensor], x: Sequence[Tensor], B: int) -> Tensor:
        """All C critics on the same input parts ``x_k [R·L, rows, d_k] -> Q [C, R, N, B]``."""
        C = len(params[0]) // (self.R * self.L)
        x = self._for_critics(x, C)
        return self.ci.q_layout(
            mlp_forward(params, x, self.cfg.activation, self._critic_ln, self._mm), C, self.R, self.N, B
        )

    @staticmethod
    def _for_critics(x: Sequence[Tensor], C: int) -> Sequence[Tensor]:
        """Critic input parts ``[R·L, rows, d_k]`` for C critic copies: twin critics read the same input,
        repeated along the group axis (``[C·R·L, rows, d_k]``); one critic reads them as they are."""
        if C == 1:
            return x
        return [p.unsqueeze(0).expand(C, *p.shape).reshape(C * p.shape[0], *p.shape[1:]) for p in x]

    def _group_sum(self, loss: Tensor) -> Tensor:
        """The scalar to differentiate from per-agent losses ``[..., R, N]``: each network's own loss
        summed over networks (a shared network's loss is the mean over its agents)."""
        return loss.sum() if self.L == self.N else loss.mean(dim=-1).sum()

    def critic_values(self, obs: Tensor, act: Tensor, target: bool = False) -> Tensor:
        """``Q_c(o, a) [C, R, N, B]`` for batch-layout ``obs [R, N, B, N, od]``, ``act [R, N, B, N, ad]``."""
        return self._critic_forward(
            self.critic_target if target else self.critic, self.ci.critic_input(obs, act), obs.shape[2]
        )

    def draw_target_noise(self, B: int) -> tuple[Tensor, Tensor | None]:
        """The random numbers of one :meth:`td_target`, drawn now: ``U[0, 1)`` for the target actors' Gumbel
        samples and, with MATD3's smoothing (``target_noise > 0``), ``N(0, 1)`` of the same shape
        ``[R·L, rows, act_dim]`` (rows: the target actors' rows per group for a batch of B)."""
        rows = B if isinstance(self.ci, LocalCriticInput) else B * self.N
        shape = (self.R * self.L, rows, self.ad)
        u = torch.rand(shape, generator=self.gen, device=self.device)
        eps = torch.randn(shape, generator=self.gen, device=self.device) if self.cfg.target_noise > 0 else None
        return u, eps

    @torch.no_grad()
    def td_target(self, batch: Batch, noise: tuple[Tensor, Tensor | None] | None = None) -> tuple[Tensor, Tensor]:
        """Critic targets ``y [R, N, B]`` (Eq. 5) and the target critics' values ``Q' [C, R, N, B]``.

        ``y = r + γ(1 − done)·min_c Q'_c(o', a')``; the min is over C critics (identity for C = 1).
        ``a'_j`` is a fresh Gumbel-softmax sample of target actor j (its tanh action on tanh heads), plus MATD3's
        clipped smoothing noise when ``target_noise > 0`` (clipped to the box on tanh heads; with
        :meth:`draw_target_noise`, the only places that read that switch). ``noise``: that method's draws (drawn
        here when None).
        """
        cfg = self.cfg
        u, eps = self.draw_target_noise(batch.rew.shape[-1]) if noise is None else noise

        def target_policy(x: Tensor) -> Tensor:
            logits = mlp_forward(self.actor_target, x, cfg.activation, cfg.apsn.layer_norm, self._mm)
            a = to_actions(logits, self.heads, self._layout, u)
            if eps is not None:
                a = smooth_target(a, cfg.target_noise, cfg.target_noise_clip, eps, self._layout)
                if self._act_mask is not None:  # padded slots stay exactly 0
                    a = a * self._real  # [G, rows, ad] * [G, 1, ad]
            return a

        q_next = self._critic_forward(
            self.critic_target, self.ci.target_input(batch.next_obs, target_policy), batch.rew.shape[-1]
        )
        y = batch.rew + cfg.gamma * (1.0 - batch.done.to(batch.rew.dtype)) * q_next.amin(dim=0)
        return y, q_next

    def _logit_penalty(self, logits: Tensor) -> Tensor:
        """``mean(logits²)`` per actor group ``[R·L]`` (the original's actor regulariser), over the real
        action slots only: a padded slot's constant PAD_LOGIT must neither count nor receive gradient."""
        if self._act_mask is None:
            return logits.square().mean(dim=(1, 2))
        sq = torch.where(self._act_mask, logits, torch.zeros((), dtype=logits.dtype, device=logits.device)).square()
        return sq.sum(dim=(1, 2)) / (self._real_count * logits.shape[1])

    @torch.no_grad()
    def _soft_update(self) -> None:
        """θ' ← θ' + τ(θ − θ') for every actor and critic target (Eqs. 18-19)."""
        torch._foreach_lerp_(self.actor_target + self.critic_target, self.actor + self.critic, self.cfg.tau)

    @torch.no_grad()
    def _finite_per_run(self, *losses: Tensor) -> Tensor:
        """``[R]`` bool: every loss and every online parameter of the run is finite.

        Targets and Adam moments are only ever mixed from online parameters and their gradients, so a
        non-finite value there shows up in the online parameters (or the losses) first. This runs on
        every update, so it first tests one sum per tensor and run (a NaN or inf survives the sum);
        only if a sum is not finite, which a float32 overflow of huge finite values can also cause,
        does it confirm with the elementwise test.
        """
        sums = [x.reshape(-1, self.R, self.N).sum(dim=(0, 2)) for x in losses]  # each [..., R, N]
        sums += [
            p.detach().reshape(-1, self.R, p[0].numel() * self.L).sum(dim=(0, 2)) for p in self.critic + self.actor
        ]
        ok = torch.isfinite(torch.stack(sums)).all(dim=0)
        if ok.all():
            return ok
        # rare: confirm elementwise, so huge but finite values (an overflowing sum) are not reported
        ok = torch.ones(self.R, dtype=torch.bool, device=self.device)
        for x in losses:
            ok &= torch.isfinite(x).reshape(-1, self.R, self.N).all(dim=2).all(dim=0)
        for p in self.critic + self.actor:
            ok &= torch.isfinite(p.detach()).reshape(-1, self.R, p[0].numel() * self.L).all(dim=2).all(dim=0)
        return ok

    # ------------------------------------------------------------------ the update

    def update(self, buffer: SamplingBuffer, beta: float = 0.4, skip: np.ndarray | None = None) -> dict[str, Tensor]:
        """One update of every agent of every run (critic, then actor and targets, then priorities).

        Returns per-run ``[R]`` or per-run-agent ``[R, N]`` tensors: ``critic_loss`` (mean over twin
        critics), ``actor_loss`` (of the latest actor step; repeated on policy-delay off-steps),
        ``q_mean`` (Q_1 on the batch), ``target_mean`` (mean y), ``td_abs_mean`` (the |δ| handed to the
        buffer), ``actor_updated`` ``[R]`` (this update stepped the actors), APSN's ``sigma`` (after
        adaptation) and ``apsn_distance``, and ``finite`` ``[R]`` (False once any loss or parameter of the
        run is non-finite); with ERE ``ere_window`` ``[R]`` (the batch's window c_k), and at ReDo's checks and
        measurements ``dormant_actor`` / ``dormant_critic`` ``[R, L]`` (:meth:`_adapt`).

        ``skip`` (bool ``[R]``, optional): runs this update leaves exactly as they were (networks, targets, Adam,
        exploration state, priorities); their statistics are reported finite. A run waiting for its data after a
        response to a change (:mod:`macph.adapt`) is skipped; the others are updated as without ``skip``.
        """
        threads = self.cfg.update_threads
        before = torch.get_num_threads()
        if not threads or threads == before:
            return self._update_skipping(buffer, beta, skip)
        torch.set_num_threads(threads)
        try:
            return self._update_skipping(buffer, beta, skip)
        finally:
            torch.set_num_threads(before)

    def _update_skipping(self, buffer: SamplingBuffer, beta: float, skip: np.ndarray | None) -> dict[str, Tensor]:
        if skip is None or not bool(np.any(skip)):
            return self._update(buffer, beta, None)
        runs = torch.as_tensor(np.asarray(skip, dtype=bool), device=self.device)
        kept = self.save_runs()
        stats = self._update(buffer, beta, runs)
        self.load_runs(kept, runs)
        stats["finite"] = stats["finite"] | runs
        return stats

    def _critic_loss(
        self,
        critic: list[Tensor],
        b: Batch,
        noise: tuple[Tensor, Tensor | None],
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """The critic step's arithmetic before its backward, a pure function of tensors (compiled with
        ``learner.compile``): the scalar to differentiate, the loss per critic ``[C, R, N]``, ``δ [C, R, N, B]``
        (detached), the mean of Q_1 ``[R, N]`` and the mean target ``[R, N]``."""
        y, _ = self.td_target(b, noise)
        q = self._critic_forward(critic, self.ci.critic_input(b.obs, b.act), b.rew.shape[-1])  # [C, R, N, B]
        td = q - y  # δ = Q − y (Eq. 4)
        lc = critic_loss(self.cfg.critic_loss, td, b.weights.expand_as(td), self.cfg.huber_delta)  # [C, R, N]
        return self._group_sum(lc), lc.detach(), td.detach(), q.detach()[0].mean(dim=-1), y.mean(dim=-1)

    def _actor_loss(
        self,
        actor: list[Tensor],
        critic: list[Tensor],
        b: Batch,
        u: Tensor,
        explore_noise: list[Tensor],
    ) -> tuple[Tensor, Tensor, Tensor | None]:
        """The actor step's arithmetic before its backward (policy gradient Eq. 17 through the Gumbel sample
        ``u``), a pure function of tensors: the scalar to differentiate, the loss ``[R, L]`` (detached), and
        APSN's distance ``d [R, N]`` measured with the actor as it is before this step (None for Gumbel
        exploration; its clean logits are shared with the loss)."""
        cfg, R, L = self.cfg, self.R, self.L
        own_obs = self.ci.actor_obs(b.obs)  # [R·L, rows, od]: the observations each actor acts on
        logits = mlp_forward(actor, own_obs, cfg.activation, cfg.apsn.layer_norm, self._mm)
        d = self._distance(actor, own_obs, logits, explore_noise)
        a_new = to_actions(logits, self.heads, self._layout, u)  # Gumbel sample; tanh heads: deterministic
        critic1 = [p.detach()[: R * L] for p in critic]  # Q_1 only, updated critic, no critic grads
        q_pi = self._critic_forward(critic1, self.ci.actor_input(b.obs, b.act, a_new), b.rew.shape[-1])[0]
        la = -q_pi.mean(dim=-1) + cfg.actor_reg * self._logit_penalty(logits).reshape(R, L)  # [R, N]
        return self._group_sum(la), la.detach(), d

    def _distance(
        self, actor: list[Tensor], own_obs: Tensor, logits: Tensor | None, noise: list[Tensor]
    ) -> Tensor | None:
        """APSN's distance ``d [R, N]`` (None without parameter noise: nothing to measure)."""
        if not isinstance(self.exploration, ParamNoiseExploration):
            return None
        return self.exploration.distance(actor, own_obs, logits, noise)

    def _update(self, buffer: SamplingBuffer, beta: float, skip: Tensor | None) -> dict[str, Tensor]:
        cfg, R, N, L = self.cfg, self.R, self.N, self.L
        groups = getattr(buffer, "groups", N)
        if groups != L:
            raise ValueError(
                f"update: the buffer samples {groups} batch(es) per run, this learner trains {L} agent group(s) "
                f"(build it with make_buffer(..., groups=cfg.agent_groups(n_agents)))"
            )
        b = _to_device(self._sample(buffer, beta), self.device)
        B = b.rew.shape[-1]
        do_actor = self.n_updates % cfg.policy_delay == 0
        # Every random number of the update, drawn first in the order the arithmetic uses them (target
        # actions, APSN's fresh perturbation, the actor's Gumbel sample): the arithmetic below is then a
        # pure function of tensors, the same eager or compiled, and the generator's stream is the same.
        target_noise = self.draw_target_noise(B)
        own_shape = (R * L, B * (N // L), self.ad)  # the actors' rows: own B, or a shared actor's B·N
        explore_noise = self.exploration.draw_adapt_noise(self.actor, own_shape)
        actor_u = torch.rand(own_shape, generator=self.gen, device=self.device) if do_actor else None
        fns = self._fns

        # --- critic (Eq. 9 / Eq. 16); the loss is summed over networks: each gets exactly its own gradient
        _, lcd, td, q_mean, y_mean = fns.critic.step(self.critic, self.critic, b, target_noise)
        clip_grad_norm_per_group_(self.critic, cfg.grad_clip)
        self._step(self.opt_critic, self.critic, "critic", self.C, skip)

        # --- actor every policy_delay-th update (policy gradient Eq. 17 through the Gumbel sample)
        if actor_u is not None:
            _, la, d = fns.actor.step(self.actor, self.actor, self.critic, b, actor_u, explore_noise)
            clip_grad_norm_per_group_(self.actor, cfg.grad_clip)
            self._step(self.opt_actor, self.actor, "actor", 1, skip)
            self._soft_update()
            self._last_actor_loss = la
            self.n_actor_updates += 1
        else:
            d = fns.distance(self.actor, self.ci.actor_obs(b.obs), None, explore_noise)
        # --- exploration adaptation (APSN, Eq. 14) from the distance measured before the actor step
        stats: dict[str, Tensor] = {}
        if d is not None and isinstance(self.exploration, ParamNoiseExploration):
            stats.update(self.exploration.step_sigma(d))

        # --- priorities (Eq. 6): |δ|, the max over twin critics
        td_abs = td.abs().amax(dim=0)  # [R, N, B]
        # A diverged run must not stop the others: its non-finite |δ| become priority 0 (+ε in
        # the buffer); the run is reported through ``finite`` and stopped by the training loop.
        zero = torch.zeros((), device=self.device)
        td_abs = torch.where(torch.isfinite(td_abs), td_abs, zero)
        if skip is None:
            buffer.update_priorities(b.indices, td_abs)  # to host in the buffer
        else:  # a skipped run's priorities stay as they were
            buffer.update_priorities(b.indices, td_abs, runs=(~skip).cpu().numpy())
        self.n_updates += 1

        stats.update(
            critic_loss=lcd.mean(dim=0),
            actor_loss=self._last_actor_loss,
            q_mean=q_mean,
            target_mean=y_mean,
            td_abs_mean=td_abs.mean(dim=-1),
            actor_updated=torch.full((R,), do_actor, dtype=torch.bool, device=self.device),
            finite=self._finite_per_run(lcd, self._last_actor_loss),
        )
        if self._ere_window is not None:
            stats["ere_window"] = torch.full((R,), float(self._ere_window), device=self.device)
        stats.update(self._adapt(b))
        return stats

    # ------------------------------------------------------------------ adaptation mechanisms (docs/readings.md, M1-M5)

    def _sample(self, buffer: SamplingBuffer, beta: float) -> Batch:
        """This update's batch: ``buffer.sample(B, beta)``, or with ERE (``cfg.ere``, read here only) a uniform
        draw from the newest c_k transitions, c_k = max(⌊N·η^(k·1000/K)⌋, c_min) for the k-th update of its
        burst of K (k = ``n_updates mod K``, N = ``replay.capacity``), η annealed over the training's progress,
        which the β of the call tells (``ReplayConfig.progress_at``; docs/readings.md M4)."""
        ere = self.cfg.ere
        if not ere.enabled:
            self._ere_window = None
            return buffer.sample(self.cfg.batch_size, beta)
        sample_recent = getattr(buffer, "sample_recent", None)
        if sample_recent is None:
            raise ValueError(
                f"learner.ere: the buffer ({type(buffer).__name__}) has no sample_recent; ERE needs uniform "
                "replay (make_buffer with replay.kind='uniform')"
            )
        eta = ere_eta(ere.eta0, self.cfg.replay.progress_at(beta), ere.anneal)
        c = ere_window(self.n_updates % ere.burst, ere.burst, eta, self.cfg.replay.capacity, ere.c_min)
        self._ere_window = c
        return sample_recent(self.cfg.batch_size, c)

    @torch.no_grad()
    def _adapt(self, b: Batch) -> dict[str, Tensor]:
        """The mechanisms due after update ``n_updates`` (the one place that reads ``cfg.reset``,
        ``cfg.shrink_perturb`` and ``cfg.redo``), between updates, in place: ReDo's measurement (on this update's
        batch, with the networks as this update left them) and recycling, then shrink-and-perturb, then the
        reset. Returns ReDo's statistics at its measuring updates: ``dormant_actor`` and ``dormant_critic``
        ``[R, L]`` (the fraction of each network's hidden units that are dormant before recycling; the mean over
        twin critics), else nothing."""
        cfg, n = self.cfg, self.n_updates
        out: dict[str, Tensor] = {}
        redo = cfg.redo
        check = redo.enabled and n % redo.every == 0
        if check or (redo.measure_every > 0 and n % redo.measure_every == 0):
            dead_actor, dead_critic = self._dormant(b, redo.tau)
            out["dormant_actor"] = dormant_fraction(dead_actor).reshape(self.R, self.L)
            out["dormant_critic"] = dormant_fraction(dead_critic).reshape(self.C, self.R, self.L).mean(dim=0)
            if check:
                self._recycle(dead_actor, dead_critic)
        sp = cfg.shrink_perturb
        if sp.enabled and n % sp.every == 0:
            self._reinitialise(sp.shrink, sp.perturb, STREAM_SHRINK_PERTURB)
        if cfg.reset.enabled and n % cfg.reset.every == 0:
            self._reinitialise(0.0, 1.0, STREAM_RESET)
            self.exploration.reset_scale()
        return out

    @torch.no_grad()
    def _reinitialise(self, shrink: float, perturb: float, stream: int) -> None:
        """θ ← shrink·θ + perturb·θ_fresh for every actor, critic and target parameter, θ_fresh the networks a
        fresh learner would draw from run r's generator for the event ``(stream, n_updates)``; then a fresh Adam
        (zero moments, step 0) for actors and critics. (0, 1) is a reset (Nikishin et al.), (0.4, 0.1)
        shrink-and-perturb (Ash & Adams)."""
        fresh = self._init_networks(event_generators(self.seed, self.R, stream, self.n_updates))
        for net, new in zip((self.actor, self.critic, self.actor_target, self.critic_target), fresh, strict=True):
            shrink_perturb_(net, new, shrink, perturb)
        self._pad_(self.actor, self.actor_target)  # exactly 0 and PAD_LOGIT again after a shrink-perturb
        zero_optimizer_state_(self.opt_actor)
        zero_optimizer_state_(self.opt_critic)

    @torch.no_grad()
    def _dormant(self, b: Batch, tau: float) -> tuple[list[Tensor], list[Tensor]]:
        """ReDo's dormant units of every hidden layer, bool ``[G, hidden]`` each: the actors' (G = R·L) on the
        observations they act on in batch ``b``, the critics' (G = C·R·L) on its replayed ``(o, a)``."""
        cfg = self.cfg
        actor_h = hidden_activations(self._actor_view, (self.ci.actor_obs(b.obs),), cfg.activation, cfg.apsn.layer_norm)
        parts = self._for_critics(self.ci.critic_input(b.obs, b.act), self.C)
        critic_h = hidden_activations([p.detach() for p in self.critic], parts, cfg.activation, self._critic_ln)
        return [dormant_units(h, tau) for h in actor_h], [dormant_units(h, tau) for h in critic_h]

    @torch.no_grad()
    def _recycle(self, dead_actor: list[Tensor], dead_critic: list[Tensor]) -> None:
        """ReDo's recycling (:func:`~macph.learner.adaptation.recycle_`) of the online actors and critics, the
        fresh incoming weights from run r's generator for the event ``(STREAM_REDO, n_updates)`` (drawn whatever
        is dormant, so a run's draws never depend on its data)."""
        gens = event_generators(self.seed, self.R, STREAM_REDO, self.n_updates)
        fresh_actor = [t.to(self.device) for t in init_mlp(self._a_sizes, (1, self.R, self.L), gens)]
        fresh_critic = [t.to(self.device) for t in init_mlp(self._c_sizes, (self.C, self.R, self.L), gens)]
        recycle_(self.actor, self.opt_actor, dead_actor, fresh_actor)
        recycle_(self.critic, self.opt_critic, dead_critic, fresh_critic)

    # ------------------------------------------------------------------ per-run responses (macph.adapt)

    def _step(self, opt: torch.optim.Optimizer, params: list[Tensor], name: str, C: int, skip: Tensor | None) -> None:
        """``opt.step()``; runs counting their own Adam steps (after :meth:`reinitialise_runs`) then take a fresh
        Adam's step instead (:func:`~macph.learner.per_run.fresh_adam_rows_`). Without such runs: ``opt.step()``."""
        own = self._own_steps[name]
        if not bool((own >= 0).any()):
            opt.step()
            return
        tracked = own >= 0
        if skip is not None:
            tracked &= ~skip.cpu()
        rows = group_rows(tracked.to(self.device), self.L, C)
        before = take_rows(params, rows)
        opt.step()
        if bool(tracked.any()):
            k = group_rows(own + 1, self.L, C)[rows.cpu()]
            fresh_adam_rows_(opt, params, rows, before, k.to(self.device))
            own[tracked] += 1
            own[own >= OWN_STEPS] = -1  # its corrections are the shared ones now

    @torch.no_grad()
    def save_runs(self) -> dict[str, Any]:
        """A copy of every run's learning state (networks, targets, Adam moments and own step counts, the
        exploration state, the latest actor loss) that :meth:`load_runs` puts back for chosen runs."""
        nets = {n: [p.detach().clone() for p in getattr(self, n)] for n in _NETWORKS}
        moments = {}
        for name, opt, params in (("actor", self.opt_actor, self.actor), ("critic", self.opt_critic, self.critic)):
            moments[name] = [{k: opt.state[p][k].clone() for k in _MOMENTS} if p in opt.state else None for p in params]
        return {
            "nets": nets,
            "moments": moments,
            "own_steps": {k: v.clone() for k, v in self._own_steps.items()},
            "exploration": copy.deepcopy(self.exploration.state_dict()),
            "last_actor_loss": self._last_actor_loss.clone(),
        }

    @torch.no_grad()
    def load_runs(self, saved: dict[str, Any], runs: Tensor, parts: Sequence[str] = ("actor", "critic")) -> None:
        """Put the runs ``runs`` (bool ``[R]``) of ``saved`` (:meth:`save_runs`) back, for the networks ``parts``
        (with their targets and Adam); the exploration state and actor loss go back with the actor."""
        runs = runs.to(self.device)
        for part in parts:
            C = self.C if part == "critic" else 1
            rows = group_rows(runs, self.L, C)
            for n in (part, f"{part}_target"):
                put_rows(getattr(self, n), rows, [t[rows] for t in saved["nets"][n]])
            opt = self.opt_critic if part == "critic" else self.opt_actor
            for p, m in zip(getattr(self, part), saved["moments"][part], strict=True):
                if p not in opt.state:
                    continue
                for k in _MOMENTS:
                    opt.state[p][k][rows] = 0.0 if m is None else m[k][rows]
            cpu_runs = runs.cpu()
            self._own_steps[part][cpu_runs] = saved["own_steps"][part][cpu_runs]
        if "actor" in parts:
            self.exploration.load_runs(saved["exploration"], runs)
            self._last_actor_loss[runs] = saved["last_actor_loss"][runs]

    @torch.no_grad()
    def reinitialise_runs(self, runs: Tensor, parts: Sequence[str], event: int) -> None:
        """Draw the networks ``parts`` (``actor``, ``critic``; each with its target) of the runs ``runs`` (bool
        ``[R]``) anew, as a fresh learner would, from run r's generator for the response ``event`` (its own stream,
        so the draw depends only on the run's seed and the event), with a fresh Adam for them: zero moments and
        an own step count from 0 (:mod:`macph.learner.per_run`). Other runs and networks are untouched."""
        fresh = self._init_networks(event_generators(self.seed, self.R, STREAM_RESPONSE, event))
        new = dict(zip(_NETWORKS, fresh, strict=True))
        runs = runs.to(self.device)
        for part in parts:
            C = self.C if part == "critic" else 1
            rows = group_rows(runs, self.L, C)
            for n in (part, f"{part}_target"):
                put_rows(getattr(self, n), rows, [t[rows] for t in new[n]])
            opt = self.opt_critic if part == "critic" else self.opt_actor
            for p in getattr(self, part):
                for k in _MOMENTS:
                    if p in opt.state:
                        opt.state[p][k][rows] = 0.0
            self._own_steps[part][runs.cpu()] = 0

    # ------------------------------------------------------------------ checkpoints

    def _meta(self) -> dict[str, Any]:
        return {
            "num_runs": self.R,
            "n_agents": self.N,
            "obs_dim": self.od,
            "act_heads": self.heads,
            "n_critics": self.C,
            "agent_groups": self.L,
        }

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit-identically: networks, targets, Adam, noise, counters, RNG, and the
        base seed (the adaptation mechanisms draw their fresh networks from it and ``n_updates``)."""
        return {
            "meta": self._meta(),
            "actor": [p.detach().cpu().clone() for p in self.actor],
            "critic": [p.detach().cpu().clone() for p in self.critic],
            "actor_target": [p.cpu().clone() for p in self.actor_target],
            "critic_target": [p.cpu().clone() for p in self.critic_target],
            "opt_actor": _to_host(copy.deepcopy(self.opt_actor.state_dict())),
            "opt_critic": _to_host(copy.deepcopy(self.opt_critic.state_dict())),
            "exploration": _to_host(self.exploration.state_dict()),
            "n_updates": self.n_updates,
            "n_actor_updates": self.n_actor_updates,
            "last_actor_loss": self._last_actor_loss.cpu().clone(),
            "generator": self.gen.get_state(),
            # the adaptation mechanisms' fresh draws come from (seed, run, event, n_updates): nothing else to save
            "seed": self.seed,
            "own_steps": {k: v.clone() for k, v in self._own_steps.items()},
        }

    @torch.no_grad()
    def load_state_dict(self, sd: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` in place (the optimisers keep pointing at the same tensors)."""
        meta = self._meta()
        got = dict(sd["meta"])
        got["act_heads"] = tuple(got["act_heads"])
        got.setdefault("agent_groups", got.get("n_agents"))  # checkpoints before parameter sharing
        if got != meta:
            raise ValueError(f"load_state_dict: checkpoint is for {got}, this learner is {meta}")
        for name in ("actor", "critic", "actor_target", "critic_target"):
            for p, v in zip(getattr(self, name), sd[name]):
                p.copy_(v)
        self.opt_actor.load_state_dict(copy.deepcopy(sd["opt_actor"]))
        self.opt_critic.load_state_dict(copy.deepcopy(sd["opt_critic"]))
        self.exploration.load_state_dict(sd["exploration"])
        self.n_updates = int(sd["n_updates"])
        self.n_actor_updates = int(sd["n_actor_updates"])
        self.seed = int(sd.get("seed", self.seed))  # checkpoints before the adaptation mechanisms: the constructor's
        self._last_actor_loss = sd["last_actor_loss"].to(self.device).clone()
        for k, v in sd.get("own_steps", {}).items():  # checkpoints before the responses: every run shared
            self._own_steps[k].copy_(v)
        try:
            self.gen.set_state(sd["generator"])
        except RuntimeError:  # a checkpoint written on another kind of device: its stream does not carry over
            self.gen.manual_seed(derived_seed(self.seed, 1 << 20, self.n_updates))
