"""Headless rendering of batched worlds with Pillow, GIF/PNG output and a scripted demo policy."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from .scenarios import LANDMARK_COLORS, Communication
from .vec_env import VecEnv, make_vec_env

__all__ = ["render_world", "save_gif", "save_png", "greedy_policy", "render_episode"]

AGENT_COLOR = (0.35, 0.35, 0.85)
"""simple_spread agent colour."""
LANDMARK_COLOR = (0.25, 0.25, 0.25)
"""simple_spread landmark colour (and MPE obstacle colour)."""
NEUTRAL_AGENT = (0.25, 0.25, 0.25)


def _rgb(c: Sequence[float], scale: float = 255.0) -> tuple[int, int, int]:
    return tuple(int(round(min(max(x, 0.0), 1.0) * scale)) for x in c)  # type: ignore[return-value]


def render_world(env: VecEnv, world: int = 0, size: int = 400, extent: float = 1.5) -> np.ndarray:
    """RGB frame of world ``world``, uint8 ``[size, size, 3]``.

    The view is the fixed square ``[-extent, extent]^2`` (y up). Agents and landmarks use MPE's
    colours; in communication each agent wears the colour of the landmark it must reach (which only
    its partner observes). Obstacles of the current phase are drawn even when hidden from agents
    (hatched outline = hidden, solid = visible).
    """
    ss = 2  # draw at twice the size and downsample: cheap anti-aliasing
    S = size * ss
    img = Image.new("RGB", (S, S), (255, 255, 255))
    d = ImageDraw.Draw(img)
    w = env.world
    N, L = w.N, w.L
    pos = w.pos[world]

    def circle(p: np.ndarray, r: float, fill, outline=(0, 0, 0), width: int = 2) -> None:  # noqa: ANN001
        cx = (p[0] / extent + 1.0) * S / 2
        cy = (1.0 - p[1] / extent) * S / 2
        rr = r / extent * S / 2
        d.ellipse([cx - rr, cy - rr, cx + rr, cy + rr], fill=fill, outline=outline, width=width)

    sc = env.scenario
    comm = isinstance(sc, Communication)
    for k in np.flatnonzero(w.obstacle_active):
        e = N + L + int(k)
        hidden = not env.phase.visible
        circle(pos[e], w.size[e], _rgb((0.55, 0.55, 0.55) if hidden else LANDMARK_COLOR), width=6 if hidden else 2)
    for l in range(L):
        col = LANDMARK_COLORS[l] if comm else LANDMARK_COLOR
        circle(pos[N + l], w.size[N + l], _rgb(col))
    for i in range(N):
        if isinstance(sc, Communication):
            partner = sc.partner[i]
            col = LANDMARK_COLORS[sc.goal[world, partner]]
        else:
            col = AGENT_COLOR
        circle(pos[i], w.size[i], _rgb(col))
    img = img.resize((size, size), Image.Resampling.LANCZOS)
    d = ImageDraw.Draw(img)
    lines = [f"{env.name}  t={env.t}  phase={env.phase_index}"]
    if comm:
        for i in range(N):
            c = w.comm[world, i]
            lines.append(f"agent_{i} says " + ("_" if not np.any(c) else "ABCDEFGHIJ"[int(np.argmax(c))]))
    for j, line in enumerate(lines):
        d.text((6, 4 + 12 * j), line, fill=(0, 0, 0))
    return np.asarray(img, dtype=np.uint8)


def save_gif(frames: Sequence[np.ndarray], path: str | Path, fps: int = 10) -> Path:
    """Write RGB frames (uint8 ``[H, W, 3]`` each) as a looping GIF; returns the path."""
    if not frames:
        raise ValueError("frames must not be empty, got 0 frames")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ims = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    ims[0].save(path, save_all=True, append_images=ims[1:], duration=int(1000 / fps), loop=0)
    return path


def save_png(frame: np.ndarray, path: str | Path) -> Path:
    """Write one RGB frame as PNG; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.asarray(frame, dtype=np.uint8)).save(path)
    return path


def greedy_policy(env: VecEnv, kp: float = 5.0, kd: float = 2.5) -> np.ndarray:
    """Scripted soft actions float32 ``[W, N, act_dim]`` from the true world state (privileged).

    Navigation: agents are matched greedily to landmarks (closest pair first) and head for them.
    Communication: each agent heads for its own target and says the one-hot of the landmark its
    partner must reach. Movement is a PD controller ``F = kp * (target - p) - kd * v`` (clipped to the
    action range), translated into the soft action vector of the env's convention.
    """
    w, sc = env.world, env.scenario
    W, N, L = w.W, w.N, w.L
    pos = w.pos[:, :N]
    act = np.zeros((W, N, env.act_dim), dtype=np.float32)
    if isinstance(sc, Communication):
        target_l = sc.goal[:, sc.partner]  # agent i must reach the landmark its partner knows
        act[np.arange(W)[:, None], np.arange(N)[None, :], 5 + sc.goal] = 1.0
    else:
        # Greedy matching, closest (agent, landmark) pair first; a loop over N, not in the env step.
        dist = np.linalg.norm(w.pos[:, None, N : N + L] - pos[:, :, None], axis=-1)  # [W, N, L]
        target_l = np.zeros((W, N), dtype=np.int64)
        ar = np.arange(W)
        for _ in range(min(N, L)):
            flat = dist.reshape(W, -1).argmin(axis=1)
            a, l = np.divmod(flat, L)
            target_l[ar, a] = l
            dist[ar, a, :] = np.inf
            dist[ar, :, l] = np.inf
    target = w.pos[np.arange(W)[:, None], N + target_l]
    f = kp * (target - pos) - kd * w.vel
    f = np.clip(f, -1.0, 1.0)
    sign = np.sign(w.act_to_force[1, 0])  # +1: u_x = a1 - a2 (mpe); -1: u_x = a2 - a1 (pettingzoo)
    fx, fy = f[..., 0] * sign, f[..., 1] * sign
    act[..., 1], act[..., 2] = np.maximum(fx, 0), np.maximum(-fx, 0)
    act[..., 3], act[..., 4] = np.maximum(fy, 0), np.maximum(-fy, 0)
    return act


def render_episode(
    scenario: str,
    path: str | Path,
    seed: int = 0,
    phase_index: int | None = None,
    convention: str = "mpe",
    size: int = 400,
) -> Path:
    """Roll out :func:`greedy_policy` for one episode of one world and write a GIF (first frame = reset).

    ``phase_index`` selects a phase of the scenario's schedule (e.g. 1 = obstacles for the ``-ns``
    scenarios); ``None`` plays episode 0.
    """
    env = make_vec_env(scenario, 1, seed, convention)
    episode = 0 if phase_index is None else env.schedule.first_episode(phase_index)
    env.reset(episode)
    frames = [render_world(env, 0, size)]
    done = False
    while not done:
        _, _, done = env.step(greedy_policy(env))
        frames.append(render_world(env, 0, size))
    return save_gif(frames, path)
