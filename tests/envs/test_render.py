"""Headless rendering, GIF/PNG output and the scripted demo policy."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from macph.envs import make_vec_env
from macph.envs.render import greedy_policy, render_episode, render_world, save_png


def test_render_episode_writes_gif(tmp_path: Path) -> None:
    p = render_episode("navigation-ns", tmp_path / "nav.gif", seed=1, phase_index=1, size=120)
    im = Image.open(p)
    assert im.n_frames == 26 and im.size == (120, 120)
    p2 = render_episode("communication", tmp_path / "com.gif", seed=1, size=120)
    assert Image.open(p2).n_frames == 26


def test_frames_show_entities_with_mpe_colours(tmp_path: Path) -> None:
    env = make_vec_env("communication", 2, seed=0)
    env.reset()
    f = render_world(env, 1, size=200)
    assert f.shape == (200, 200, 3) and f.dtype == np.uint8
    # Landmark colours appear (red, green and blue channels dominate somewhere).
    for c in range(3):
        others = [k for k in range(3) if k != c]
        assert np.any((f[..., c].astype(int) - f[..., others].max(-1)) > 60)
    assert save_png(f, tmp_path / "f.png").exists()


def test_greedy_policy_beats_random() -> None:
    for scenario in ("navigation", "communication"):
        for convention in ("mpe", "pettingzoo"):
            env = make_vec_env(scenario, 32, seed=0, convention=convention)
            rng = np.random.default_rng(0)
            ret = {}
            for name in ("greedy", "random"):
                env.reset()
                total, done = 0.0, False
                while not done:
                    act = greedy_policy(env) if name == "greedy" else rng.uniform(0, 1, (32, env.n_agents, env.act_dim))
                    _, r, done = env.step(act.astype(np.float32))
                    total += r.mean()
                ret[name] = total
            assert ret["greedy"] > ret["random"] + 5, (scenario, convention, ret)
