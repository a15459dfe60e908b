"""The plots write non-empty PNGs, headless, for full, partial and degenerate inputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from macph.experiments.plots import (
    CurveSeries,
    plot_curves,
    plot_heatmaps,
    plot_normalised_bars,
    plot_training_curve,
    plot_zoom,
)
from macph.experiments.records import load_record, write_record

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _is_png(path: Path) -> bool:
    return path.is_file() and path.stat().st_size > 0 and path.read_bytes()[:8] == PNG_MAGIC


def _series() -> list[CurveSeries]:
    rng = np.random.default_rng(0)
    return [CurveSeries(name, rng.normal(-50 + k, 2.0, size=(3, 600))) for k, name in enumerate(["MADDPG", "MACPH"])]


def test_plot_curves_and_zoom(tmp_path: Path) -> None:
    s = _series()
    assert _is_png(plot_curves(s, tmp_path / "full.png", every=50, change_points=[300, 450], title="t"))
    assert _is_png(plot_zoom(s, tmp_path / "zoom.png", every=10, change_points=[300, 450]))
    assert _is_png(plot_zoom(s, tmp_path / "zoom_std.png", every=10))  # no change points: last quarter
    # a run in progress that has not reached the second change point yet
    assert _is_png(plot_zoom(s, tmp_path / "zoom_part.png", every=10, change_points=[300, 900], episodes=1200))


def test_plot_training_curve_from_directory(tmp_path: Path) -> None:
    ret = np.random.default_rng(1).normal(-30, 1, size=(2, 40))
    d = write_record(
        tmp_path / "run",
        {
            "preset": "macph",
            "scenario": "navigation-ns",
            "runs": 2,
            "episodes": 80,
            "change_points": [20, 60],
            "eval_every": 5,
        },
        ret,
    )
    assert _is_png(plot_training_curve(d, tmp_path / "a.png"))
    assert _is_png(plot_training_curve(load_record(d), tmp_path / "sub" / "b.png"))


def test_plot_training_curve_shorter_than_one_point(tmp_path: Path) -> None:
    d = write_record(
        tmp_path / "run", {"preset": "mac", "scenario": "navigation", "runs": 1, "episodes": 1000}, np.zeros((1, 3))
    )
    assert _is_png(plot_training_curve(d, tmp_path / "c.png"))


def test_plot_bars_and_heatmaps(tmp_path: Path) -> None:
    bars = {"navigation": ((32, 128, 256), (0.0, 1.0, 0.65)), "communication": ((32, 64), (0.0, 1.0))}
    assert _is_png(plot_normalised_bars(bars, tmp_path / "f4.png"))
    grid = np.array([[-60.0, np.nan, -70.0], [-56.4, -58.0, -82.88]])
    heat = {"navigation": ((0.2, 0.3), (0.05, 0.1, 0.2), grid), "communication": ((0.2,), (0.1,), np.array([[np.nan]]))}
    assert _is_png(plot_heatmaps(heat, tmp_path / "f5.png"))


def test_mean_ci_band_is_the_t_interval_of_the_mean() -> None:
    """Runs (0, 2) at one point: mean 1, s = sqrt(2), t_{0.975,1} = 12.706: half-width 12.706 * sqrt(2)/sqrt(2)."""
    from macph.experiments.plots import mean_ci_band

    mean, half = mean_ci_band(np.array([[0.0], [2.0]]))
    assert mean[0] == 1.0 and abs(half[0] - 12.7062) < 1e-3
    assert mean_ci_band(np.array([[5.0, 6.0]]))[1].tolist() == [0.0, 0.0]
