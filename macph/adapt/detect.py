"""Change detectors that need no change point: they watch per-episode statistics of every run and raise an alarm
per run (docs/readings.md, "The change detector").

One small protocol (:class:`Detector`): :meth:`~Detector.observe` takes one episode's statistic of every run
(``[R]``) and returns the runs that alarm now (bool ``[R]``); :meth:`~Detector.restart` starts chosen runs
afresh (after a response their learner is new, so is its level); ``state_dict`` / ``load_state_dict`` make a
resume exact. Everything is batched over runs (numpy arrays ``[R]``).

:class:`PageHinkley`: a one-sided Page–Hinkley test for a drop of the mean of ``block``-episode means of the
team return. After a (re)start a run calibrates: its block means from episode ``calibrate_from`` to
``arm_at`` give σ (a robust standard deviation of their first differences, MAD / 0.6745 / √2, insensitive to a
learning trend) and the running mean x̄ starts there; from ``arm_at`` on each block mean x updates x̄ (its mean
since ``calibrate_from``) and m ← m + (x − x̄ + δσ), M ← max(M, m); an alarm is raised when M − m > λσ (δ =
``drift``, λ = ``threshold``), and the run restarts.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from macph.adapt.config import DetectConfig

__all__ = ["Detector", "PageHinkley", "make_detector", "robust_sigma"]


class Detector(Protocol):
    """Per-run change detection from one statistic per episode."""

    def observe(self, x: np.ndarray) -> np.ndarray: ...

    def restart(self, runs: np.ndarray) -> None: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, sd: dict[str, Any]) -> None: ...


def robust_sigma(blocks: np.ndarray) -> np.ndarray:
    """``[R]``: MAD(first differences) / 0.6745 / √2 of each row of ``blocks`` ``[R, K]`` (NaN-padded rows: their
    finite prefix): the standard deviation of i.i.d. noise around a smooth trend."""
    out = np.full(blocks.shape[0], np.nan)
    for r, row in enumerate(blocks):
        row = row[np.isfinite(row)]
        if row.size >= 3:
            d = np.diff(row)
            out[r] = np.median(np.abs(d - np.median(d))) / 0.6745 / np.sqrt(2.0)
    return out


class PageHinkley:
    """The one-sided Page–Hinkley test of the module docstring for ``R`` runs."""

    def __init__(self, cfg: DetectConfig, runs: int) -> None:
        self.cfg, self.R = cfg, int(runs)
        self.k_cal = (cfg.arm_at - cfg.calibrate_from) // cfg.block
        """Block means per calibration."""
        self.episodes = np.zeros(self.R, dtype=np.int64)  # since the run's (re)start
        self.acc = np.zeros(self.R)
        self.cal = np.full((self.R, self.k_cal), np.nan)
        self.sigma = np.full(self.R, np.nan)
        self.sum = np.zeros(self.R)  # of block means since calibrate_from
        self.count = np.zeros(self.R, dtype=np.int64)
        self.m = np.zeros(self.R)
        self.M = np.zeros(self.R)

    def restart(self, runs: np.ndarray) -> None:
        r = np.asarray(runs, dtype=bool)
        self.episodes[r] = 0
        self.acc[r] = 0.0
        self.cal[r] = np.nan
        self.sigma[r] = np.nan
        self.sum[r] = 0.0
        self.count[r] = 0
        self.m[r] = 0.0
        self.M[r] = 0.0

    def statistic(self) -> np.ndarray:
        """``[R]``: (M − m) / σ, the current excursion in σ (NaN before a run is armed)."""
        return (self.M - self.m) / self.sigma

    def observe(self, x: np.ndarray) -> np.ndarray:
        """One episode's team return of every run ``[R]``; returns the runs that alarm (and restart them)."""
        cfg = self.cfg
        x = np.asarray(x, dtype=np.float64)
        ok = np.isfinite(x)  # a failed run's NaN return is never evidence
        self.acc += np.where(ok, x, 0.0)
        self.episodes += 1
        alarm = np.zeros(self.R, dtype=bool)
        if self.episodes[0] % cfg.block != 0 and np.all(self.episodes == self.episodes[0]):
            return alarm  # the common case: no run completed a block this episode
        done = self.episodes % cfg.block == 0
        for r in np.flatnonzero(done):
            xb = self.acc[r] / cfg.block
            self.acc[r] = 0.0
            e = int(self.episodes[r])
            if e <= cfg.calibrate_from:
                continue
            self.sum[r] += xb
            self.count[r] += 1
            if e <= cfg.arm_at:
                self.cal[r, (e - cfg.calibrate_from) // cfg.block - 1] = xb
                if e == cfg.arm_at:
                    s = float(robust_sigma(self.cal[r : r + 1])[0])
                    self.sigma[r] = s if s > 0 else np.nan
                continue
            if not np.isfinite(self.sigma[r]):
                continue
            mean = self.sum[r] / self.count[r]
            self.m[r] += xb - mean + cfg.drift * self.sigma[r]
            self.M[r] = max(self.M[r], self.m[r])
            if self.M[r] - self.m[r] > cfg.threshold * self.sigma[r]:
                alarm[r] = True
        if alarm.any():
            self.restart(alarm)
        return alarm

    def state_dict(self) -> dict[str, Any]:
        names = ("episodes", "acc", "cal", "sigma", "sum", "count", "m", "M")
        return {n: getattr(self, n).copy() for n in names}

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        for n, v in sd.items():
            setattr(self, n, np.asarray(v).copy())


def make_detector(cfg: DetectConfig, runs: int) -> Detector:
    """The detector ``cfg.kind`` names, for ``runs`` runs."""
    if cfg.kind == "page_hinkley":
        return PageHinkley(cfg, runs)
    raise ValueError(f"adapt.detect.kind must be page_hinkley, got {cfg.kind!r}")
