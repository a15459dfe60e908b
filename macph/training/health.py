"""Runs that go non-finite are stopped alone: which run, why, and its last good checkpoint kept."""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
import torch

from macph.training.run_dir import RunDirectory

__all__ = ["RunFailures"]


class RunFailures:
    """The runs of a training stopped on non-finite values (``failed``: run -> message).

    A failed run's actions are zeroed and its returns recorded as NaN by the loop; the checkpoint before
    its failure is kept as ``checkpoint.run<r>-last-good.pt``; the other runs go on. Every run failed:
    ``all_failed``, and the training ends with status failed.
    """

    def __init__(self, runs: int, run_dir: RunDirectory, log: Callable[[str], None]) -> None:
        self.runs, self.dir, self.log = runs, run_dir, log
        self.failed: dict[int, str] = {}

    @property
    def all_failed(self) -> bool:
        """No run is left."""
        return len(self.failed) == self.runs

    def stop(self, mask: np.ndarray, what: str, where: str) -> None:
        """Stop the runs in ``mask`` (bool ``[R]``) that are not stopped yet: non-finite ``what`` at ``where``."""
        for r in map(int, np.flatnonzero(mask)):
            if r in self.failed:
                continue
            msg = f"non-finite {what} at {where}"
            self.failed[r] = msg
            kept = self.dir.keep_copy_of_checkpoint(f"checkpoint.run{r}-last-good.pt")
            kept_at = f"its last good state is kept as {kept.name}" if kept else "it had no checkpoint yet"
            others = "no run is left" if self.all_failed else "the other runs go on"
            self.log(f"error: run {r} stopped: {msg}; {kept_at}; {others}")

    def check_actions(self, act: np.ndarray, where: str) -> None:
        """Stop the runs whose actions ``[R, ...]`` are not all finite, then zero the failed runs' actions."""
        R = self.runs
        if not np.isfinite(act).all():
            self.stop(~np.isfinite(act.reshape(R, -1)).all(axis=1), "actions", where)
        if self.failed:
            act.reshape(R, -1)[list(self.failed)] = 0.0

    def check_update(self, stats: Mapping[str, torch.Tensor], where: str) -> None:
        """Stop the runs an update reports as non-finite (``stats["finite"]`` ``[R]``), naming the statistics."""
        finite = stats.get("finite")
        if finite is None or bool(finite.all()):
            return
        for r in np.flatnonzero(~finite.detach().cpu().numpy().astype(bool)):
            bad = [k for k, v in stats.items() if k != "finite" and not torch.isfinite(v[r]).all()]
            self.stop(np.arange(self.runs) == r, ", ".join(bad) or "parameters", where)
