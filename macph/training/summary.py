"""``summary.md``: a short human-readable account of a run, its numbers from :mod:`macph.metrics`.

The final-window and stage-window means use the paper's windows (M evaluation points of
``eval_every`` episodes; M = 40 navigation, 20 communication; clipped to what the run has), the same
windows as the report and ``macph compare``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from macph.metrics import WINDOWS, eval_points, stage_bounds
from macph.rundir import SUMMARY, atomic_write_bytes
from macph.training.config import TrainConfig

__all__ = ["summary_text", "write_summary"]


def summary_text(cfg: TrainConfig, returns: np.ndarray, timer: dict[str, float], failed: dict[int, str]) -> str:
    """The summary of ``returns [R, episodes_done]`` of a run of ``cfg``."""
    done = returns.shape[1]
    lines = [
        f"# {cfg.preset} on {cfg.env or cfg.scenario}: {cfg.runs} run(s) x {done} episodes",
        "",
        f"Team return per episode (sum over the {cfg.episode_length} steps of the team reward)."
        if cfg.env is None
        else f"Team return per episode (mean over agents of each agent's reward summed over the {cfg.episode_length} steps).",
        "",
    ]
    every = cfg.eval_every
    pts = eval_points(returns, every)
    m = WINDOWS.get(cfg.base_scenario, 40)
    with np.errstate(all="ignore"):
        if pts.shape[1]:
            lines.append(f"- first evaluation point (episodes 1-{every}): {np.nanmean(pts[:, 0]):.2f}")
            lines.append(
                f"- last evaluation point: {np.nanmean(pts[:, -1]):.2f} (per run: "
                + ", ".join(f"{v:.2f}" for v in pts[:, -1])
                + ")"
            )
        cps = [c for c in cfg.resolved_change_points if c < done]
        if not cfg.resolved_change_points and pts.shape[1]:
            k = min(m, pts.shape[1])
            per_run = pts[:, -k:].mean(axis=1)
            lines.append(
                f"- final-window mean (last {k} points of {every} episodes, Eq. 20): {np.nanmean(per_run):.2f} "
                f"(per run: " + ", ".join(f"{v:.2f}" for v in per_run) + ")"
            )
        for k, (a, b) in enumerate(stage_bounds(cps, done) if cfg.resolved_change_points and done else ()):
            w = min(b - a, m * every)
            lines.append(
                f"- stage {k + 1} (episodes {a}-{b}), mean of its last {w} episodes: "
                f"{np.nanmean(returns[:, b - w : b]):.2f}"
            )
    spent = sum(timer.values())
    if spent > 0:
        lines.append(
            "- wall clock of this session's loop: "
            + ", ".join(f"{k} {v:.1f} s ({100 * v / spent:.0f}%)" for k, v in timer.items())
        )
    if failed:
        lines += ["", "Stopped runs:"] + [f"- run {r}: {msg}" for r, msg in sorted(failed.items())]
    lines += [
        "",
        "Files: config.yaml (the run's record), returns.npy, evals.csv, curve.png, tb/ (TensorBoard), checkpoint.pt",
    ]
    return "\n".join(lines) + "\n"


def write_summary(
    out: Path, cfg: TrainConfig, returns: np.ndarray, timer: dict[str, float], failed: dict[int, str]
) -> Path:
    """Write :func:`summary_text` as the run directory's ``summary.md`` (atomically)."""
    path = Path(out) / SUMMARY
    atomic_write_bytes(path, summary_text(cfg, returns, timer, failed).encode())
    return path
