"""Behaviour policies: Gumbel-softmax sampling (MADDPG) and adaptive parameter-space noise (APSN).

Both act on actor-group layout: observations ``[G, rows, obs_dim]`` with G = R·N groups (run-major),
actions ``[G, rows, act_dim]``. Only the *behaviour* differs; the learning actor, the critics, the
targets and the policy gradient are the same for both (the perturbed actor is used only to act).
:func:`make_exploration` is the one place that reads ``LearnerConfig.exploration``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch import Tensor

from macph.buffers.config import per_run
from macph.learner.actions import ActionLayout, add_action_noise, normalised, to_actions
from macph.learner.config import ActionNoiseConfig, ApsnConfig, LearnerConfig
from macph.learner.networks import mlp_forward

__all__ = ["GumbelExploration", "ParamNoiseExploration", "make_exploration"]


class GumbelExploration:
    """Action-space noise on the online actor: a soft Gumbel-softmax sample (temperature 1) per softmax head
    (MADDPG), and on tanh heads the deterministic action plus Gaussian noise of std σ·half-range, clipped to the box
    (DDPG/TD3; σ from ``ActionNoiseConfig``, decayed over the acting steps counted here)."""

    def __init__(
        self,
        heads: Sequence[int],
        num_runs: int,
        n_agents: int,
        generator: torch.Generator,
        activation: str = "relu",
        layer_norm: bool = False,
        layout: ActionLayout | None = None,
        noise: ActionNoiseConfig | None = None,
    ) -> None:
        self.heads = tuple(heads)
        self.activation = activation
        self.layer_norm = layer_norm
        self.R, self.N = num_runs, n_agents
        self.gen = generator
        self.layout = layout
        self.noise = noise or ActionNoiseConfig()
        self.steps = 0
        """Exploring acting steps so far (calls of :meth:`act`), the clock of σ's decay."""

    @property
    def action_sigma(self) -> float:
        """The tanh heads' current σ (in half-ranges)."""
        return self.noise.sigma_at(self.steps)

    def act(self, params: Sequence[Tensor], obs: Tensor) -> Tensor:
        """``obs [R·N, rows, obs_dim] -> actions [R·N, rows, act_dim]`` (fresh noise every call)."""
        logits = mlp_forward(params, obs, self.activation, self.layer_norm)
        u = torch.rand(logits.shape, generator=self.gen, device=logits.device)
        a = to_actions(logits, self.heads, self.layout, u)
        if self.layout is not None and self.layout.any_tanh:
            eps = torch.randn(logits.shape, generator=self.gen, device=logits.device)
            a = add_action_noise(a, self.layout, self.action_sigma, eps)
        self.steps += 1
        return a

    def reset_noise(self, params: Sequence[Tensor]) -> None:
        """No episode-level state: a no-op."""

    def reset_scale(self, runs: Tensor | None = None) -> None:
        """No adaptive scale (a learner reset, ``LearnerConfig.reset``): a no-op."""

    def load_runs(self, sd: dict[str, Any], runs: Tensor) -> None:
        """No per-run state (the decay clock of tanh heads' σ is shared by the runs): a no-op."""

    def draw_adapt_noise(self, params: Sequence[Tensor], logits_shape: tuple[int, ...]) -> list[Tensor]:
        """The random numbers one :meth:`adapt` consumes: none."""
        return []

    def adapt(
        self,
        params: Sequence[Tensor],
        obs: Tensor,
        clean_logits: Tensor | None = None,
        noise: Sequence[Tensor] | None = None,
    ) -> dict[str, Tensor]:
        """Nothing to adapt; returns no statistics."""
        return {}

    def state_dict(self) -> dict[str, Any]:
        return {"steps": self.steps}

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        self.steps = int(sd.get("steps", 0))  # checkpoints before tanh heads: no decay clock (nothing decayed)


class ParamNoiseExploration:
    """Adaptive parameter-space noise (paper Section 4.2; Plappert et al. 2018, OpenAI baselines).

    - ``sigma [R, N]``: one noise scale per (run, agent), starting at σ_0.
    - Behaviour actor ``θ̃ = θ + ε, ε ~ N(0, σ²I)`` on every weight and bias (Eq. 11), drawn by
      :meth:`reset_noise` at each episode start from the actor *as it is then* and kept fixed for
      the episode, even if the actor is updated meanwhile (baselines' perturbed copy).
    - Acting (``cfg.sample``, read in :meth:`act` only): a Gumbel-softmax sample of the perturbed
      logits, as MADDPG's actor acts (the design), or their per-head softmax (Eq. 12, the first reading).
    - :meth:`adapt` (once per update): a *separate, fresh* perturbation at the current σ (baselines'
      "adaptive_param_noise_actor"); ``d = sqrt(mean over batch and action dims of (x(clean) −
      x(perturbed))²)`` with x = softmax (the default; baselines' formula), the logits, or a
      Gumbel-softmax sample drawn with the same noise for both (``cfg.distance``, read in
      :meth:`distance` only); then σ ← α·σ if d ≤ σ_des else σ/α (Eq. 14).
    """

    def __init__(
        self,
        heads: Sequence[int],
        num_runs: int,
        n_agents: int,
        generator: torch.Generator,
        cfg: ApsnConfig,
        actor_params: Sequence[Tensor],
        activation: str = "relu",
        act_mask: Tensor | None = None,
        layout: ActionLayout | None = None,
    ) -> None:
        self.heads = tuple(heads)
        self.layout = layout
        """Tanh slots act with the perturbed actor's tanh (no action noise); None: softmax heads only."""
        self.activation = activation
        self.layer_norm = cfg.layer_norm
        self.R, self.N = num_runs, n_agents
        self.gen = generator
        self.cfg = cfg
        self.real = None if act_mask is None else act_mask.to(torch.float32)
        """float ``[G, 1, act_dim]``: 1 on real action slots, 0 on padded ones (a third-party env's agents with
        fewer actions); the distance averages over real slots only. None: every slot is real."""
        # σ_0 and σ_des may be per run (ApsnConfig): [R, 1] columns broadcast over the run's groups
        device = actor_params[0].device
        sigma0 = torch.tensor(per_run(cfg.sigma0, num_runs, "learner.apsn.sigma0"), dtype=torch.float32, device=device)
        self.sigma = sigma0.reshape(num_runs, 1).repeat(1, n_agents)
        self._sigma0 = self.sigma.clone()
        """σ_0 per (run, agent group) ``[R, N]``, what :meth:`reset_scale` restores."""
        self.last_distance = torch.zeros(num_runs, n_agents, device=device)
        self.perturbed: list[Tensor] = [torch.empty_like(p, requires_grad=False) for p in actor_params]
        self.reset_noise(actor_params)

    def _perturb_into(self, params: Sequence[Tensor], out: Sequence[Tensor]) -> None:
        """``out_l ← θ_l + σ_group·N(0, 1)`` for every tensor (no autograd)."""
        sig = self.sigma.reshape(-1, 1, 1)  # [R·N, 1, 1] broadcasts over each group's tensor
        for p, o in zip(params, out):
            torch.randn(o.shape, generator=self.gen, out=o)
            o.mul_(sig).add_(p.detach())

    @torch.no_grad()
    def reset_noise(self, params: Sequence[Tensor]) -> None:
        """Resample the behaviour perturbation at the current σ (call at every episode start)."""
        self._perturb_into(params, self.perturbed)

    @torch.no_grad()
    def reset_scale(self, runs: Tensor | None = None) -> None:
        """σ back to σ_0 in place (a learner reset, ``LearnerConfig.reset``: a fresh learner's noise scale), for
        every run or the runs ``runs`` (bool ``[R]``); the behaviour perturbation is redrawn at the next episode
        start, from the reset actor."""
        if runs is None:
            self.sigma.copy_(self._sigma0)
        else:
            self.sigma[runs] = self._sigma0[runs]

    @torch.no_grad()
    def load_runs(self, sd: dict[str, Any], runs: Tensor) -> None:
        """The runs ``runs`` (bool ``[R]``) of :meth:`state_dict` ``sd`` back: σ and the last distance (the
        behaviour perturbation is redrawn at the next episode start)."""
        self.sigma[runs] = sd["sigma"].to(self.sigma.device)[runs]
        self.last_distance[runs] = sd["last_distance"].to(self.sigma.device)[runs]

    @torch.no_grad()
    def act(self, params: Sequence[Tensor], obs: Tensor) -> Tensor:
        """``obs [R·N, rows, obs_dim] -> softmax of the perturbed actor [R·N, rows, act_dim]``.

        With ``ApsnConfig.sample`` (the default) a Gumbel-softmax sample of the perturbed logits, as MADDPG's
        actor acts; without it the deterministic per-head softmax (the first reading)."""
        logits = mlp_forward(self.perturbed, obs, self.activation, self.layer_norm)
        if self.cfg.sample:
            u = torch.rand(logits.shape, generator=self.gen, device=logits.device)
            return to_actions(logits, self.heads, self.layout, u)
        return to_actions(logits, self.heads, self.layout)

    def draw_adapt_noise(self, params: Sequence[Tensor], logits_shape: tuple[int, ...]) -> list[Tensor]:
        """The random numbers one :meth:`adapt` consumes, drawn now, in the order it uses them: ``N(0, 1)`` of
        every actor tensor's shape (the fresh perturbation), then, for ``distance="sample"``, ``U[0, 1)`` of
        the logits' shape ``[R·N, B, act_dim]`` (the shared Gumbel noise). The update draws them before its
        arithmetic so that the arithmetic is a pure function of tensors (and can be compiled)."""
        out = [torch.randn(p.shape, generator=self.gen, device=p.device) for p in params]
        if self.cfg.distance == "sample":
            out.append(torch.rand(logits_shape, generator=self.gen, device=params[0].device))
        return out

    @torch.no_grad()
    def distance(
        self,
        params: Sequence[Tensor],
        obs: Tensor,
        clean_logits: Tensor | None = None,
        noise: Sequence[Tensor] | None = None,
    ) -> Tensor:
        """RMS distance ``d [R, N]`` between the clean actor and a fresh perturbation (``cfg.distance``).

        ``obs [R·N, B, obs_dim]`` are each (run, agent)'s own observations from the update's batch;
        ``clean_logits`` (same rows) may be passed to reuse the actor loss's forward pass; ``noise`` is
        :meth:`draw_adapt_noise`'s output (drawn here when None). A pure function of its tensors.
        """
        if noise is None:
            noise = self.draw_adapt_noise(params, (obs.shape[0], obs.shape[1], sum(self.heads)))
        sig = self.sigma.reshape(-1, 1, 1)  # [R·N, 1, 1] broadcasts over each group's tensor
        fresh = [e * sig + p.detach() for e, p in zip(noise, params)]
        if clean_logits is None:
            clean_logits = mlp_forward([p.detach() for p in params], obs, self.activation, self.layer_norm)
        clean, noisy = clean_logits.detach(), mlp_forward(fresh, obs, self.activation, self.layer_norm)
        # tanh slots: tanh(z), the action in half-ranges of its box (baselines' DDPG distance on its tanh outputs)
        if self.cfg.distance == "softmax":
            diff = normalised(clean, self.heads, self.layout) - normalised(noisy, self.heads, self.layout)
        elif self.cfg.distance == "logits":
            diff = clean - noisy
        else:  # "sample": the acted actions, one Gumbel noise for both
            u = noise[len(params)]
            diff = normalised(clean, self.heads, self.layout, u) - normalised(noisy, self.heads, self.layout, u)
        if self.real is None:
            return diff.square().mean(dim=(1, 2)).sqrt().reshape(self.R, self.N)
        per_slot = (diff.square() * self.real).sum(dim=(1, 2)) / (self.real.sum(dim=(1, 2)) * diff.shape[1])
        return per_slot.sqrt().reshape(self.R, self.N)

    @torch.no_grad()
    def step_sigma(self, d: Tensor) -> dict[str, Tensor]:
        """Move σ one step from the measured distance ``d [R, N]`` (Eq. 14); returns ``{"sigma", "apsn_distance"}``."""
        a = self.cfg.alpha
        dev = d.device
        des = torch.tensor(
            per_run(self.cfg.sigma_des, self.R, "learner.apsn.sigma_des"), dtype=torch.float32, device=dev
        )
        grow, shrink = torch.tensor(a, device=dev), torch.tensor(1.0 / a, device=dev)
        factor = torch.where(d <= des.reshape(self.R, 1), grow, shrink)  # σ_des [R, 1]: per run
        # A non-finite d (a diverged run) leaves that run's σ unchanged rather than spreading NaN.
        factor = torch.where(torch.isfinite(d), factor, torch.tensor(1.0, device=dev))
        self.sigma.mul_(factor)
        self.last_distance.copy_(d)
        return {"sigma": self.sigma.clone(), "apsn_distance": d}

    @torch.no_grad()
    def adapt(
        self,
        params: Sequence[Tensor],
        obs: Tensor,
        clean_logits: Tensor | None = None,
        noise: Sequence[Tensor] | None = None,
    ) -> dict[str, Tensor]:
        """Measure ``d`` and move σ one step (Eq. 14); returns ``{"sigma", "apsn_distance"}`` ``[R, N]``."""
        return self.step_sigma(self.distance(params, obs, clean_logits, noise))

    def state_dict(self) -> dict[str, Any]:
        return {
            "sigma": self.sigma.clone(),
            "last_distance": self.last_distance.clone(),
            "perturbed": [p.clone() for p in self.perturbed],
        }

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        self.sigma.copy_(sd["sigma"])
        self.last_distance.copy_(sd["last_distance"])
        for p, q in zip(self.perturbed, sd["perturbed"]):
            p.copy_(q)


def make_exploration(
    cfg: LearnerConfig,
    heads: Sequence[int],
    num_runs: int,
    n_agents: int,
    generator: torch.Generator,
    actor_params: Sequence[Tensor],
    act_mask: Tensor | None = None,
    layout: ActionLayout | None = None,
) -> GumbelExploration | ParamNoiseExploration:
    """The behaviour policy chosen by ``cfg.exploration`` (the only place that reads that switch);
    ``act_mask`` bool ``[G, 1, act_dim]`` marks the real action slots (None: all); ``layout`` the tanh slots
    (:func:`~macph.learner.actions.action_layout`; None: softmax heads only)."""
    if cfg.exploration == "gumbel":
        return GumbelExploration(
            heads, num_runs, n_agents, generator, cfg.activation, cfg.apsn.layer_norm, layout, cfg.action_noise
        )
    if cfg.exploration == "param_noise":
        return ParamNoiseExploration(
            heads, num_runs, n_agents, generator, cfg.apsn, actor_params, cfg.activation, act_mask, layout
        )
    raise ValueError(f"LearnerConfig.exploration must be 'gumbel' or 'param_noise', got {cfg.exploration!r}")
