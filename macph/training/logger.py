"""What a training logs per evaluation point: ``evals.csv`` and TensorBoard.

``evals.csv`` has one row per evaluation point: ``episode, mean_return, original_view, run0..,
greedy_mean, greedy_run0..`` (greedy cells empty when no greedy episodes were run). The original MADDPG
code logged the sum over agents of the shared reward, N × our team return: ``original_view``.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from macph.rundir import EVALS, TENSORBOARD, atomic_write_bytes

if TYPE_CHECKING:  # imported when the first TensorBoard point is written
    from torch.utils.tensorboard import SummaryWriter

__all__ = ["RunLogger"]


class RunLogger:
    """The evaluation log and TensorBoard events of one run directory."""

    def __init__(self, out: Path, runs: int, n_agents: int, eval_every: int, tensorboard: bool) -> None:
        self.out, self.runs, self.n_agents, self.every, self.tb = Path(out), runs, n_agents, eval_every, tensorboard
        self._writer: SummaryWriter | None = None
        """The TensorBoard writer, opened at the first point (``tensorboard`` on)."""
        self.pending: dict[str, list[np.ndarray]] = {}
        """The updates' statistics since the last evaluation point (saved in checkpoints)."""

    def collect(self, stats: Mapping[str, Any]) -> None:
        """Keep one update's statistics (tensors ``[R]`` or ``[R, N]``) for the next TensorBoard point."""
        for k, v in stats.items():
            if k != "finite":
                self.pending.setdefault(k, []).append(v.detach().float().cpu().numpy())

    # ------------------------------------------------------------------ evals.csv
    def header(self) -> list[str]:
        R = self.runs
        return (
            ["episode", "mean_return", "original_view"]
            + [f"run{r}" for r in range(R)]
            + ["greedy_mean"]
            + [f"greedy_run{r}" for r in range(R)]
        )

    def row(self, ep: int, per_run: np.ndarray, greedy: np.ndarray | None) -> list[Any]:
        with np.errstate(all="ignore"):
            mean = float(np.nanmean(per_run)) if np.isfinite(per_run).any() else math.nan
        g = [""] * (self.runs + 1) if greedy is None else [float(greedy.mean()), *map(float, greedy)]
        return [ep, mean, self.n_agents * mean, *map(float, per_run), *g]

    def append(self, ep: int, per_run: np.ndarray, greedy: np.ndarray | None) -> None:
        path = self.out / EVALS
        new = not path.exists()
        with open(path, "a", newline="") as fh:
            w = csv.writer(fh)
            if new:
                w.writerow(self.header())
            w.writerow(self.row(ep, per_run, greedy))

    def rewrite(self, returns: np.ndarray, episodes_done: int) -> None:
        """Rebuild evals.csv from ``returns [R, episodes]`` up to ``episodes_done`` (after a resume the rows
        past the checkpoint are dropped; rows already logged, with their greedy returns, are kept)."""
        path = self.out / EVALS
        old: dict[int, list[str]] = {}
        if path.exists():
            with open(path, newline="") as fh:
                rows = list(csv.reader(fh))
            old = {int(r[0]): r for r in rows[1:] if r and r[0].isdigit()}
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(self.header())
        every = self.every
        for ep in range(every, episodes_done + 1, every):
            if ep in old:
                w.writerow(old[ep])
            else:
                with np.errstate(all="ignore"):
                    w.writerow(self.row(ep, returns[:, ep - every : ep].mean(axis=1), None))
        atomic_write_bytes(path, buf.getvalue().encode())

    # ------------------------------------------------------------------ TensorBoard
    def tensorboard(
        self,
        ep: int,
        per_run: np.ndarray,
        greedy: np.ndarray | None,
        buffer_stats: dict[str, float],
    ) -> None:
        """Returns, greedy returns, the buffer's statistics and the means of the updates' statistics since
        the last point (APSN's σ per run and agent group at the latest update); then starts a new point."""
        update_stats, self.pending = self.pending, {}
        if not self.tb:
            return
        if self._writer is None:
            from torch.utils.tensorboard import SummaryWriter

            self._writer = SummaryWriter(str(self.out / TENSORBOARD), purge_step=ep)
        w = self._writer
        w.add_scalar("train/return", float(np.nanmean(per_run)), ep)
        for r, v in enumerate(per_run):
            w.add_scalar(f"train/return_run{r}", float(v), ep)
        if greedy is not None:
            w.add_scalar("eval/greedy_return", float(greedy.mean()), ep)
        for key, value in buffer_stats.items():
            w.add_scalar(f"replay/{key}", value, ep)
        for key, values in update_stats.items():
            arr = np.stack(values)  # [updates, R, ...]
            with np.errstate(all="ignore"):
                w.add_scalar(f"train/{key}", float(np.nanmean(arr)), ep)
                if key == "sigma" and arr.ndim == 3:
                    for r in range(arr.shape[1]):
                        for i in range(arr.shape[2]):  # one σ per agent, or one per run (share_params)
                            tag = f"agent{i}" if arr.shape[2] == self.n_agents else "shared"
                            w.add_scalar(f"apsn/sigma_run{r}_{tag}", float(arr[-1, r, i]), ep)
        w.flush()

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
