"""What a training logs per evaluation point: ``evals.csv`` and TensorBoard.

``evals.csv`` has one row per evaluation point: ``episode, mean_return, original_view, run0..,
greedy_mean, greedy_run0..`` (greedy cells empty when no greedy episodes were run). The original MADDPG
code logged the sum over agents of the shared reward, N × our team return: ``original_view`` (for a
third-party env, whose ``mean_return`` is the mean over agents as in ``returns.npy``: the sum over agents). When the
agents form more than one team (names before the last ``_``, :mod:`macph.metrics.teams`; e.g. mpe2
simple_tag's ``adversary`` and ``agent``), the row ends with ``team_<name>`` columns: the mean over runs
of each team's return (the mean over its agents) in the same block; TensorBoard gets
``train/return_team_<name>``. Runs of one team (every built-in scenario) have no such columns.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from macph.metrics.teams import teams
from macph.rundir import EVALS, TENSORBOARD, RunDirError, append_bytes, atomic_write_bytes

if TYPE_CHECKING:  # imported when the first TensorBoard point is written
    from torch.utils.tensorboard import SummaryWriter

__all__ = ["RunLogger"]


class RunLogger:
    """The evaluation log and TensorBoard events of one run directory."""

    def __init__(
        self, out: Path, runs: int, n_agents: int, eval_every: int, tensorboard: bool, agents: Sequence[str] = ()
    ) -> None:
        self.out, self.runs, self.n_agents, self.every, self.tb = Path(out), runs, n_agents, eval_every, tensorboard
        found = teams(agents) if agents else {}
        self.teams: dict[str, list[int]] = found if len(found) > 1 else {}
        """Team name -> agent indices, when the agents form more than one team (else empty: no team columns)."""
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
            + [f"team_{name}" for name in self.teams]
        )

    def team_means(self, agent_block: np.ndarray | None) -> dict[str, float]:
        """Each team's return in a block ``agent_block [R, episodes, N]``: the mean over its agents, the block's
        episodes and the runs still going (NaN rows skipped); empty for one team."""
        if not self.teams or agent_block is None:
            return {}
        out = {}
        for name, idx in self.teams.items():
            part = np.asarray(agent_block[:, :, idx], dtype=np.float64)
            with np.errstate(all="ignore"):
                out[name] = float(np.nanmean(part)) if np.isfinite(part).any() else math.nan
        return out

    def row(
        self, ep: int, per_run: np.ndarray, greedy: np.ndarray | None, agent_block: np.ndarray | None = None
    ) -> list[Any]:
        with np.errstate(all="ignore"):
            mean = float(np.nanmean(per_run)) if np.isfinite(per_run).any() else math.nan
        g = [""] * (self.runs + 1) if greedy is None else [float(greedy.mean()), *map(float, greedy)]
        t = self.team_means(agent_block)
        return [ep, mean, self.n_agents * mean, *map(float, per_run), *g, *(t.get(n, "") for n in self.teams)]

    def append(
        self, ep: int, per_run: np.ndarray, greedy: np.ndarray | None, agent_block: np.ndarray | None = None
    ) -> None:
        """Add the evaluation point's row (the header first, to a new file), whole or not at all."""
        path = self.out / EVALS
        buf = io.StringIO(newline="")
        w = csv.writer(buf)
        if not path.exists():
            w.writerow(self.header())
        w.writerow(self.row(ep, per_run, greedy, agent_block))
        append_bytes(path, buf.getvalue().encode())

    def rewrite(self, returns: np.ndarray, episodes_done: int, agent_returns: np.ndarray | None = None) -> None:
        """Rebuild evals.csv from ``returns [R, episodes]`` (and ``agent_returns [R, episodes, N]`` for the team
        columns) up to ``episodes_done`` (after a resume the rows past the checkpoint are dropped; rows already
        logged, with their greedy returns, are kept)."""
        path = self.out / EVALS
        old: dict[int, list[str]] = {}
        if path.exists():
            try:
                rows = list(csv.reader(io.StringIO(path.read_bytes().decode("utf-8"), newline="")))
            except UnicodeDecodeError as exc:
                raise RunDirError(
                    f"{path} is damaged: not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start}); "
                    f"restore it, or delete it to rebuild it from the checkpoint (its greedy returns are then lost)"
                ) from None
            except csv.Error as exc:
                raise RunDirError(f"{path} is damaged: not a CSV file ({exc}); restore or delete it") from None
            old = {int(r[0]): r for r in rows[1:] if r and r[0].isascii() and r[0].isdigit()}
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(self.header())
        every = self.every
        for ep in range(every, episodes_done + 1, every):
            if ep in old:
                w.writerow(old[ep])
            else:
                block = None if agent_returns is None else agent_returns[:, ep - every : ep]
                with np.errstate(all="ignore"):
                    w.writerow(self.row(ep, returns[:, ep - every : ep].mean(axis=1), None, block))
        atomic_write_bytes(path, buf.getvalue().encode())

    # ------------------------------------------------------------------ TensorBoard
    def tensorboard(
        self,
        ep: int,
        per_run: np.ndarray,
        greedy: np.ndarray | None,
        buffer_stats: dict[str, float],
        agent_block: np.ndarray | None = None,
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
        for name, value in self.team_means(agent_block).items():
            w.add_scalar(f"train/return_team_{name}", value, ep)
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
