"""``summary.md``: a short human-readable account of a run, its numbers from :mod:`macph.metrics`.

The final-window and stage-window means use the paper's windows (M evaluation points of
``eval_every`` episodes; M = 40 navigation, 20 communication; clipped to what the run has), the same
windows as the report and ``macph compare``. A run with more than one team of agents (names before the
last ``_``: :mod:`macph.metrics.teams`) also gets each team's final-window mean with its 95 % CI over runs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from macph.metrics import WINDOWS, eval_points, final_window, stage_bounds, team_scores, teams
from macph.metrics.intervals import interval
from macph.rundir import SUMMARY, atomic_write_bytes
from macph.training.config import TrainConfig

__all__ = ["summary_text", "team_lines", "write_summary"]


def summary_text(
    cfg: TrainConfig,
    returns: np.ndarray,
    timer: dict[str, float],
    failed: dict[int, str],
    agent_returns: np.ndarray | None = None,
    agents: list[str] | None = None,
) -> str:
    """The summary of ``returns [R, episodes_done]`` of a run of ``cfg`` (and of ``agent_returns [R, episodes_done,
    N]`` per team when ``agents`` names more than one team)."""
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
    # no point yet when every block is longer than the training (eval_every may be any 64-bit integer)
    pts = eval_points(returns, every) if every <= done else np.zeros((returns.shape[0], 0))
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
            k = final_window(pts.shape[1], m)  # the paper's M, or the last third of a shorter run
            per_run = pts[:, -k:].mean(axis=1)
            lines.append(
                f"- final-window mean (last {k} of {pts.shape[1]} points of {_episodes(every)}, Eq. 20): {np.nanmean(per_run):.2f} "
                f"(per run: " + ", ".join(f"{v:.2f}" for v in per_run) + ")"
            )
        for k, (a, b) in enumerate(stage_bounds(cps, done) if cfg.resolved_change_points and done else ()):
            w = min(b - a, m * every)
            lines.append(
                f"- stage {k + 1} (episodes {a}-{b}), mean of its last {w} episodes: "
                f"{np.nanmean(returns[:, b - w : b]):.2f}"
            )
        lines += adaptation_lines(cfg, returns)
    spent = sum(timer.values())
    if spent > 0:
        lines.append(
            "- wall clock of this session's loop: "
            + ", ".join(f"{k} {v:.1f} s ({100 * v / spent:.0f}%)" for k, v in timer.items())
        )
    lines += team_lines(cfg, agent_returns, agents)
    if failed:
        lines += ["", "Stopped runs:"] + [f"- run {r}: {msg}" for r, msg in sorted(failed.items())]
    lines += [
        "",
        "Files: config.yaml (the run's record), returns.npy, agent_returns.npy, evals.csv, curve.png, "
        "tb/ (TensorBoard), checkpoint.pt",
    ]
    return "\n".join(lines) + "\n"


def adaptation_lines(cfg: TrainConfig, returns: np.ndarray) -> list[str]:
    """Per change point of a built-in non-stationary run: the adaptation metrics (mean over runs; per run in
    the report and ``macph compare``), normalised by the new world's scripted and random levels where they
    were measured (``docs/suite.md``). Nothing for a stationary run, a third-party env, or a change without a
    full window after it yet."""
    from macph.envs.reference import reference_levels
    from macph.metrics.adaptation import (
        drop_depth,
        dynamic_regret,
        post_change_auc,
        pre_change_level,
        recovery_time,
        windows,
    )

    cps = list(cfg.resolved_change_points)
    if cfg.env is not None or not cps:
        return []
    ret = np.asarray(returns, dtype=np.float64)
    ret = ret[np.all(np.isfinite(ret), axis=1)]
    if ret.shape[0] == 0:
        return []
    levels: list[tuple[float, float] | None] = []
    for ph in cfg.resolved_phases:
        found = reference_levels(cfg.scenario, ph, cfg.convention)
        ok = "scripted" in found and "random" in found
        levels.append((float(found["scripted"]["mean"]), float(found["random"]["mean"])) if ok else None)
    E = ret.shape[1]
    bounds = stage_bounds([c for c in cps if c < E], E)
    out = []
    for k in range(len(bounds) - 1):
        prev, (c, stop) = bounds[k][0], bounds[k + 1]
        W, w = windows(stop - c)
        if stop - c < W:
            break
        pre = pre_change_level(ret, c, prev)
        times, recovered = recovery_time(ret, c, stop, prev, w)
        line = (
            f"- change {k + 1} (episode {c}): recovery {np.mean(times):.0f} episodes (moving average of {w}; "
            f"{int(recovered.sum())}/{len(recovered)} runs regain the pre-change level {np.mean(pre):.2f})"
        )
        new_level = levels[k + 1]
        if new_level is not None:
            ref, rnd = new_level
            auc = post_change_auc(ret, c, W, rnd, ref, phase_end=stop)
            drop = drop_depth(ret, c, W, w, pre, rnd, phase_end=stop)
            fin = drop[np.isfinite(drop)]  # a run below random before the change has no drop
            line += f", AUC over {W} episodes {np.mean(auc):.2f}, drop " + (f"{fin.mean():.2f}" if fin.size else "-")
        out.append(line)
    known = [lv for lv in levels[: len(bounds)] if lv is not None]
    if out and len(known) == len(bounds):
        regret = dynamic_regret(ret, [b[0] for b in bounds[1:]], [lv[0] for lv in known], [lv[1] for lv in known])
        out.append(f"- dynamic regret (0 = the scripted reference throughout, 1 = random): {np.mean(regret):.2f}")
    return out


def team_lines(cfg: TrainConfig, agent_returns: np.ndarray | None, agents: list[str] | None) -> list[str]:
    """Each team's final-window mean (mean over its agents; the last M points of the run, or of its last stage)
    with its 95 % CI over runs, as a Markdown table; nothing for a run with one team."""
    if agent_returns is None or not agents or len(teams(agents)) < 2:
        return []
    done, every = agent_returns.shape[1], cfg.eval_every
    start = max((c for c in cfg.resolved_change_points if c < done), default=0)
    k = final_window((done - start) // every, WINDOWS.get(cfg.base_scenario, 40))
    if k < 1:
        return []
    where = f" of the stage from episode {start}" if start else ""
    lines = [
        "",
        f"Per team (agents named `<team>_<i>`): final-window mean return (last {k} points of {_episodes(every)}{where}; "
        "mean over the team's agents), 95% CI over runs (rliable bootstrap).",
        "",
        "| Team | Agents | Final-window mean | 95% CI | Runs |",
        "|---|---|---|---|---|",
    ]
    members = teams(agents)
    for team, per_run in team_scores(agent_returns, agents, every, k, start).items():
        ok = per_run[np.isfinite(per_run)]
        ci = interval(ok) if ok.size >= 2 else None
        mean = f"{ok.mean():.2f}" if ok.size else "-"
        lines.append(
            f"| {team} | {', '.join(agents[i] for i in members[team])} | {mean} | "
            f"{'-' if ci is None else f'[{ci.low:.2f}, {ci.high:.2f}]'} | {ok.size} |"
        )
    return lines


def write_summary(
    out: Path,
    cfg: TrainConfig,
    returns: np.ndarray,
    timer: dict[str, float],
    failed: dict[int, str],
    agent_returns: np.ndarray | None = None,
    agents: list[str] | None = None,
) -> Path:
    """Write :func:`summary_text` as the run directory's ``summary.md`` (atomically)."""
    path = Path(out) / SUMMARY
    atomic_write_bytes(path, summary_text(cfg, returns, timer, failed, agent_returns, agents).encode())
    return path


def _episodes(n: int) -> str:
    """``"1 episode"``, ``"10 episodes"``: what one evaluation point averages."""
    return f"{n} episode" if n == 1 else f"{n} episodes"
