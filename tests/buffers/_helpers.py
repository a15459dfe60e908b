"""Shared helpers for the buffer tests: transitions whose stored values encode (step, run, agent)."""

from __future__ import annotations

import numpy as np

from macph.buffers import ReplayBuffer

OBS, ACT = 4, 3


def transition(step: int, R: int, N: int, offset: float = 0.0) -> tuple[np.ndarray, ...]:
    """One joint transition per run, every value a function of (step, run, agent).

    obs[r, j] = [step, r, j, offset], act[r, j] = [step, r, j], rew[r, j] = 100 step + 10 r + j,
    next_obs = obs with step + 1, done[r, j] = (step % 3 == 0). ``offset`` lets a test make one
    run's data differ.
    """
    r = np.arange(R)[:, None] * np.ones((1, N))
    j = np.ones((R, 1)) * np.arange(N)[None, :]
    s = np.full((R, N), float(step))
    obs = np.stack([s, r, j, np.full((R, N), offset)], axis=-1).astype(np.float32)
    act = np.stack([s, r, j], axis=-1).astype(np.float32)
    rew = (100 * s + 10 * r + j).astype(np.float32)
    nxt = obs.copy()
    nxt[..., 0] += 1
    done = np.full((R, N), step % 3 == 0)
    return obs, act, rew, nxt, done


def fill(buf: ReplayBuffer, steps: int, start: int = 0) -> None:
    """Add ``steps`` encoded transitions (steps ``start .. start + steps - 1``)."""
    for t in range(start, start + steps):
        buf.add(*transition(t, buf.num_runs, buf.n_agents))


def step_at_slot(slot: np.ndarray, n_added: int, capacity: int) -> np.ndarray:
    """Which step a FIFO ring of ``capacity`` holds in ``slot`` after ``n_added`` adds."""
    slot = np.asarray(slot)
    wraps = (n_added - 1 - slot) // capacity  # how many times the slot's last write wrapped
    return slot + capacity * wraps


def chi_square(counts: np.ndarray, expected_p: np.ndarray) -> float:
    """Pearson's statistic of ``counts`` against probabilities ``expected_p`` (all cells > 0)."""
    n = counts.sum()
    e = n * expected_p
    return float(((counts - e) ** 2 / e).sum())


def chi2_critical(df: int) -> float:
    """The 1 - 1e-4 quantile of chi-square(df): scipy when present, else a table."""
    try:
        from scipy.stats import chi2
    except ImportError:  # pragma: no cover - scipy is optional
        table = {7: 29.8775, 11: 37.3670, 15: 44.2632, 19: 50.7955, 29: 66.1517, 31: 69.1057}
        return table[df]
    return float(chi2.ppf(1 - 1e-4, df))
