"""Defaults that fit an env that is not the paper's (docs/design-choices.md, "Third-party environments"): SISL's
episode limit, a phase's own limit in the truncation warning, a module in the working directory, the env's real agent
count in the record, learning_starts in env steps, a short run's final window."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

from macph.envs.external import ExternalVecEnv, episode_limit, load_env_factory
from macph.metrics import final_window
from macph.training.config import build_config

from .test_external import Tiny


class _Inner:
    max_cycles = 500  # where SISL keeps it: multiwalker's MultiWalkerEnv, under the AEC raw_env


class _Raw:
    env = _Inner()


class _Wrapped:
    unwrapped = _Raw()


def test_sisl_max_cycles_is_found_under_unwrapped_env() -> None:
    assert episode_limit(_Wrapped()) == 500
    assert episode_limit(Tiny(max_cycles=7)) == 7 and episode_limit(Tiny(max_cycles=None)) is None


def two_phase_factory(max_cycles: int = 6) -> Tiny:
    return Tiny(max_cycles=max_cycles)


def test_a_phase_is_reported_with_its_own_limit() -> None:
    logged: list[str] = []
    env = ExternalVecEnv(
        "tests.envs.test_new_env_defaults:two_phase_factory",
        1,
        0,
        episode_length=6,
        phases=[{}, {"max_cycles": 3}],
        change_points=[1],
        log=logged.append,
    )
    assert env.env_limit == 6
    env.reset(1)  # phase 1: the copies are rebuilt with max_cycles 3
    assert env.env_limit == 3
    for _ in range(4):
        env.step(np.zeros((1, 3, 4), np.float32))
    assert len(logged) == 1 and "limit is 3" in logged[0]


def test_a_module_in_the_working_directory_imports_without_pythonpath(tmp_path: Path) -> None:
    (tmp_path / "my_cwd_env_27.py").write_text(
        textwrap.dedent(
            """
            def make(**kw):
                return {"made": kw}
            """
        )
    )
    code = (
        "import sys; sys.path[:] = [p for p in sys.path if p not in ('', '.')];"
        "from macph.envs.external import load_env_factory;"
        "print(load_env_factory('my_cwd_env_27:make')(a=1))"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "{'made': {'a': 1}}" in out.stdout
    assert callable(load_env_factory("tests.envs.test_external:tiny_factory"))


def test_learning_starts_counts_env_steps_not_the_envs_episodes() -> None:
    env = build_config("maddpg", overrides={"env": "tests.envs.test_external:tiny_factory", "episode_length": 500})
    assert env.learning_start_transitions == 1024 * 25  # the original's 25,600 env steps, not 1024 * 500
    paper = build_config("maddpg", "navigation")
    assert paper.learning_start_transitions == 1024 * 25  # the built-in worlds: batch_size * episode_length
    assert build_config("maddpg", "navigation", overrides={"learning_starts": 2048}).learning_start_transitions == 2048


def test_a_short_runs_final_window_is_its_last_third() -> None:
    assert final_window(120, 40) == 40  # the paper's scale: unchanged
    assert final_window(60, 20) == 20
    assert final_window(8, 40) == 3  # 4,000 episodes of 500: the last 3 of 8 points, not all 8
    assert final_window(1, 40) == 1 and final_window(0, 40) == 0
