"""Runs of different worlds are never stacked: a non-default world gets its own table, without paper numbers."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from macph.experiments.records import load_record, write_record
from macph.experiments.report import group_records, world_label


def _record(root: Path, name: str, **config) -> Path:
    cfg = {"preset": "maddpg", "scenario": "navigation", "runs": 2, "episodes": 4, "eval_every": 2, **config}
    return write_record(root / name, cfg, np.zeros((2, 4), dtype=np.float32))


def test_worlds_are_grouped_apart_and_labelled(tmp_path: Path) -> None:
    plain = load_record(_record(tmp_path, "a", n_agents=3, convention="mpe", phases=None))
    four = load_record(_record(tmp_path, "b", n_agents=4))
    moved = load_record(
        _record(tmp_path, "c", scenario="navigation-ns", change_points=[2], phases=[{}, {"damping": 0.5}])
    )
    spread = load_record(_record(tmp_path, "d", scenario="external", env="mpe2.simple_spread_v4:parallel_env"))
    assert world_label(plain) == "navigation"
    assert world_label(four) == "navigation [n_agents=4]"
    assert world_label(moved) == 'navigation-ns [phases=[{},{"damping":0.5}]]'
    assert world_label(spread) == "mpe2.simple_spread_v4:parallel_env"
    groups = group_records([plain, four, moved, spread, load_record(_record(tmp_path, "e"))])
    assert sorted(g.scenario for g in groups) == sorted(
        [
            "navigation",
            "navigation [n_agents=4]",
            'navigation-ns [phases=[{},{"damping":0.5}]]',
            "mpe2.simple_spread_v4:parallel_env",
        ]
    )
    assert next(g for g in groups if g.scenario == "navigation").returns.shape[0] == 4  # a and e stacked
