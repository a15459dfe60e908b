"""Figures of the paper as PNGs: training curves (Figures 6, 7, 9, 10), Figure 4 bars, Figure 5 heatmaps.

Uses matplotlib's object API with the Agg canvas only (no pyplot, no display, no global backend
switch), so it is safe in headless runs and in worker processes. Every function returns the path it
wrote. Std bands are the standard deviation across runs (population, ``ddof=0``) of the per-run curve.
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from macph.experiments.records import RunRecord, load_record
from macph.metrics import eval_points, stage_bounds
from macph.rundir import atomic_write_bytes

__all__ = [
    "CurveSeries",
    "plot_curves",
    "plot_zoom",
    "plot_training_curve",
    "draw_run_curve",
    "plot_normalised_bars",
    "plot_heatmaps",
]

_DPI = 110


@dataclass(frozen=True, eq=False)
class CurveSeries:
    """One line of a training-curve plot: a label and the per-episode team returns ``[R, E]``."""

    label: str
    returns: np.ndarray


def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=_DPI)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | os.PathLike[str]) -> Path:
    """Draw ``fig`` into memory, then write it atomically (a failed write keeps the previous file)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    atomic_write_bytes(out, buf.getvalue())
    return out


BAND = "shaded: 95% CI of the mean over runs (t interval), not the std"
"""What the bands of the curve figures show (written under every such figure)."""


def mean_ci_band(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per point: the mean over runs and the half-width of its 95 % t interval, ``t_{0.975, n-1}·s/√n``
    (0 for one run)."""
    n = pts.shape[0]
    mean = pts.mean(axis=0)
    if n < 2:
        return mean, np.zeros_like(mean)
    from scipy import stats

    return mean, stats.t.ppf(0.975, n - 1) * pts.std(axis=0, ddof=1) / np.sqrt(n)


def _thousands(ax: Axes) -> None:
    """Episode ticks as 30k, 35k, ... and few enough of them that labels never run together."""
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(nbins=5, integer=True))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v / 1000:g}k" if abs(v) >= 1000 else f"{v:g}"))


def _draw_series(ax: Axes, series: Sequence[CurveSeries], every: int, lo: int = 0, hi: int | None = None) -> None:
    """Mean over runs with its 95 % CI band, x = episode at the end of each block, restricted to [lo, hi]."""
    for s in series:
        pts = eval_points(s.returns, every)
        if pts.shape[1] == 0:
            continue
        x = (np.arange(pts.shape[1]) + 1) * every
        keep = (x > lo) & (x <= (hi if hi is not None else x[-1]))
        mean, half = mean_ci_band(pts)
        mean, half = mean[keep], half[keep]
        (line,) = ax.plot(x[keep], mean, label=s.label, linewidth=1.2)
        ax.fill_between(x[keep], mean - half, mean + half, color=line.get_color(), alpha=0.2, linewidth=0)
    _thousands(ax)


def _legend(ax: Axes) -> None:
    # Series with no complete point yet draw nothing; an empty legend only warns.
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)


def _mark_changes(ax: Axes, change_points: Sequence[int]) -> None:
    for i, c in enumerate(change_points):
        ax.axvline(c, color="0.3", linestyle="--", linewidth=1.0, label="change point" if i == 0 else None)


def _mark_references(ax: Axes, references: Mapping[str, float]) -> None:
    for i, (name, value) in enumerate(references.items()):
        ax.axhline(value, color="0.45", linestyle=":" if i else "-.", linewidth=0.9, label=name)


def plot_curves(
    series: Sequence[CurveSeries],
    path: str | os.PathLike[str],
    *,
    every: int = 500,
    change_points: Sequence[int] = (),
    title: str = "",
    ylabel: str = "team episode return",
    references: Mapping[str, float] | None = None,
) -> Path:
    """Full training view (Figures 6a, 7a, 9a, 10a): one line per series, 95% CI bands of the mean, change points dashed."""
    fig = _new_figure(7.0, 4.0)
    ax = fig.add_subplot()
    _draw_series(ax, series, every)
    _mark_changes(ax, change_points)
    _mark_references(ax, references or {})
    ax.set_xlabel(f"episode (mean of every {every})")
    ax.set_ylabel(ylabel)
    ax.set_title(f"{title}\n{BAND}" if title else BAND, fontsize=9)
    ax.grid(alpha=0.3)
    _legend(ax)
    return _save(fig, path)


def plot_zoom(
    series: Sequence[CurveSeries],
    path: str | os.PathLike[str],
    *,
    every: int = 100,
    change_points: Sequence[int] = (),
    last_episodes: int | None = None,
    episodes: int | None = None,
    title: str = "",
    ylabel: str = "team episode return",
    references: Mapping[str, float] | None = None,
) -> Path:
    """Zoomed view (Figures 6b, 7b, 9b, 10b) at cadence ``every``.

    With change points: one panel per change point spanning half the shorter neighbouring stage on
    each side. Without: one panel over the last ``last_episodes`` episodes (default: the last quarter),
    where the final-window comparison happens. ``episodes`` is the planned length (for runs in
    progress); default: the longest series.
    """
    done = max((s.returns.shape[1] for s in series), default=0)
    total = max(done, episodes or 0)
    # A run in progress may not have reached every change point yet: zoom only on those it has.
    cps = [int(c) for c in change_points if c < total]
    spans: list[tuple[int, int, int | None]]
    if cps:
        spans = []
        bounds = stage_bounds(cps, total)
        for (a, c), (_, b) in zip(bounds[:-1], bounds[1:]):
            half = max(every, min(c - a, b - c) // 2)
            spans.append((c - half, c + half, c))
    else:
        span = last_episodes if last_episodes else max(every, done // 4)
        spans = [(max(0, done - span), max(done, 1), None)]
    fig = _new_figure(max(5.0, 4.5 * len(spans)), 4.0)
    for i, (lo, hi, cp) in enumerate(spans):
        ax = fig.add_subplot(1, len(spans), i + 1)
        _draw_series(ax, series, every, lo, hi)
        if cp is None:
            _mark_references(ax, {k: v for k, v in (references or {}).items() if k.startswith("scripted")})
        else:
            _mark_changes(ax, [cp])
        ax.set_xlim(lo, hi)
        ax.set_xlabel(f"episode (mean of every {every})")
        if i == 0:
            ax.set_ylabel(ylabel)
            _legend(ax)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{title}\n{BAND}" if title else BAND, fontsize=9)
    return _save(fig, path)


def plot_training_curve(record: RunRecord | str | os.PathLike[str], path: str | os.PathLike[str]) -> Path:
    """One run directory: every run's curve (thin), their mean with its 95% CI band, change points marked."""
    rec = record if isinstance(record, RunRecord) else load_record(record)
    every = rec.eval_every if rec.episodes_done >= rec.eval_every else max(1, rec.episodes_done)
    pts = eval_points(rec.returns, every)
    fig = _new_figure(7.0, 4.0)
    ax = fig.add_subplot()
    x = (np.arange(pts.shape[1]) + 1) * every
    for j, run in enumerate(pts):
        ax.plot(x, run, color="0.6", linewidth=0.6, label="runs" if j == 0 else None)
    if pts.shape[1]:
        mean, half = mean_ci_band(pts)
        ax.plot(x, mean, color="C0", linewidth=1.5, label=f"mean of {pts.shape[0]} runs")
        ax.fill_between(x, mean - half, mean + half, color="C0", alpha=0.2, linewidth=0)
    _thousands(ax)
    _mark_changes(ax, [c for c in rec.change_points if c <= rec.episodes_done])
    done = "" if rec.complete else f" ({rec.episodes_done}/{rec.episodes} episodes)"
    ax.set_title(f"{rec.preset} on {rec.scenario}{done}\n{BAND}", fontsize=9)
    ax.set_xlabel(f"episode (mean of every {every})")
    ax.set_ylabel("team episode return")
    ax.grid(alpha=0.3)
    _legend(ax)
    return _save(fig, path)


def draw_run_curve(run_dir: str | os.PathLike[str], warn=None) -> Path | None:  # noqa: ANN001
    """``run_dir/curve.png`` of a run directory; a failure is reported through ``warn`` and never raised
    (a plot must never lose a finished training)."""
    try:
        return plot_training_curve(load_record(run_dir), Path(run_dir) / "curve.png")
    except Exception as exc:  # noqa: BLE001
        if warn is not None:
            warn(f"warning: could not draw the training curve: {exc}")
        return None


def plot_normalised_bars(
    data: Mapping[str, tuple[Sequence[int], Sequence[float]]],
    path: str | os.PathLike[str],
) -> Path:
    """Figure 4: normalised final reward per transition-buffer size, one bar group per scenario.

    Args:
        data: scenario -> (buffer sizes, normalised rewards in [0, 1]).
    """
    sizes = sorted({int(s) for sz, _ in data.values() for s in sz})
    fig = _new_figure(max(5.0, 0.7 * len(sizes) + 2.0), 3.8)
    ax = fig.add_subplot()
    width = 0.8 / max(1, len(data))
    pos = {s: i for i, s in enumerate(sizes)}
    for k, (scenario, (sz, vals)) in enumerate(data.items()):
        x = np.array([pos[int(s)] for s in sz]) + (k - (len(data) - 1) / 2) * width
        bars = ax.bar(x, vals, width=width, label=scenario)
        ax.bar_label(bars, fmt="%.2f", fontsize=7)
    ax.set_xticks(range(len(sizes)), [f"size-{s}" for s in sizes])
    ax.set_ylim(0, 1.15)
    ax.set_ylabel("normalised reward")
    ax.set_title("Transition buffer size |T|")
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_heatmaps(
    data: Mapping[str, tuple[Sequence[float], Sequence[float], np.ndarray]],
    path: str | os.PathLike[str],
) -> Path:
    """Figure 5: final reward over σ_0 (rows) × σ_des (columns), one annotated panel per scenario.

    Args:
        data: scenario -> (σ_0 values, σ_des values, grid ``[len(σ_0), len(σ_des)]``; NaN = not run).
    """
    n = max(1, len(data))
    fig = _new_figure(4.2 * n, 3.8)
    for k, (scenario, (s0, sdes, grid)) in enumerate(data.items()):
        ax = fig.add_subplot(1, n, k + 1)
        g = np.asarray(grid, dtype=np.float64)
        # Paper: brown = high, blue-green = low -> matplotlib's BrBG reversed.
        im = ax.imshow(np.ma.masked_invalid(g), cmap="BrBG_r", aspect="auto", origin="upper")
        ax.set_xticks(range(len(sdes)), [f"{v:g}" for v in sdes])
        ax.set_yticks(range(len(s0)), [f"{v:g}" for v in s0])
        ax.set_xlabel("desired std σ_des")
        ax.set_ylabel("initial std σ_0")
        ax.set_title(f"({chr(ord('a') + k)}) {scenario}")
        finite = g[np.isfinite(g)]
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        for i in range(g.shape[0]):
            for j in range(g.shape[1]):
                v = g[i, j]
                # Both ends of BrBG are dark: white text there, black in the pale middle.
                t = 0.5 if np.isnan(v) or hi == lo else (v - lo) / (hi - lo)
                ax.text(
                    j,
                    i,
                    "n/a" if np.isnan(v) else f"{v:.2f}",
                    ha="center",
                    va="center",
                    fontsize=8,
                    color="white" if abs(t - 0.5) > 0.3 else "black",
                )
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    return _save(fig, path)
