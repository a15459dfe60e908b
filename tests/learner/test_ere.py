"""ERE (``learner.ere``): the window schedule c_k, η's annealing, and the batches the learner draws with it."""

from __future__ import annotations

import numpy as np
import pytest

from macph.buffers import make_buffer
from macph.learner import Learner, make_preset
from macph.learner.adaptation import ere_eta, ere_window

from .conftest import NAV


def test_the_window_schedule_by_hand():
    # c_k = max(floor(N * eta^(k * 1000 / K)), c_min): N = 1e6, eta = 0.996, K = 10; 0.996^100 = 0.669782...
    want = [1_000_000, 669_782, 448_608, 300_470, 201_249, 134_793, 90_282, 60_469, 40_501, 27_127]
    assert [ere_window(k, 10, 0.996, 1_000_000, 5000) for k in range(10)] == want
    # a smaller buffer reaches the floor c_min
    assert [ere_window(k, 10, 0.996, 100_000, 5000) for k in range(7, 10)] == [6046, 5000, 5000]
    assert ere_window(0, 1, 0.5, 300, 5000) == 5000  # c_min above the capacity: the buffer clips it to what it holds
    with pytest.raises(ValueError, match=r"k must be in \[0, 10\)"):
        ere_window(10, 10, 0.996, 100, 1)


def test_eta_anneals_linearly_to_one():
    assert ere_eta(0.996, 0.0, True) == 0.996 and ere_eta(0.996, 1.0, True) == 1.0
    assert ere_eta(0.996, 0.5, True) == pytest.approx(0.998) and ere_eta(0.996, 0.5, False) == 0.996
    assert ere_eta(0.996, 2.0, True) == 1.0  # progress is clipped


class Spy:
    """A uniform buffer that records the windows the learner asks for and the slots it gets."""

    def __init__(self, buf) -> None:
        self.buf, self.groups, self.calls = buf, buf.groups, []

    def sample_recent(self, batch_size, window):
        b = self.buf.sample_recent(batch_size, window)
        self.calls.append((window, b.indices.numpy().copy()))
        return b

    def update_priorities(self, indices, td_abs) -> None:
        pass


def _setup(ere: dict, R: int = 2, added: int = 150, share: bool = False):
    cfg = make_preset("maddpg", batch_size=8, hidden=8, share_params=share, replay={"capacity": 200}, ere=ere)
    buf = make_buffer(cfg.replay, R, 3, NAV.obs_dim, NAV.act_dim, seed=0, groups=cfg.agent_groups(3))
    rng = np.random.default_rng(0)
    for _ in range(added):
        buf.add(
            rng.standard_normal((R, 3, NAV.obs_dim)),
            rng.random((R, 3, NAV.act_dim)),
            rng.standard_normal((R, 3)),
            rng.standard_normal((R, 3, NAV.obs_dim)),
            np.zeros((R, 3)),
        )
    return Learner(cfg, NAV, R, 0), Spy(buf)


@pytest.mark.parametrize("share", [False, True])
def test_the_kth_update_of_a_burst_draws_from_the_newest_c_k(share):
    # N = 200, eta0 = 0.99, K = 4, c_min = 10: c = 200, floor(200 * 0.99^250) = 16, max(1, 10) = 10, 10
    L, spy = _setup({"enabled": True, "eta0": 0.99, "burst": 4, "c_min": 10}, share=share)
    windows = []
    for _ in range(8):
        windows.append(float(L.update(spy, 0.4)["ere_window"][0]))  # beta = beta0: progress 0, eta = eta0
    assert windows == [200, 16, 10, 10] * 2 and [c for c, _ in spy.calls] == [200, 16, 10, 10] * 2
    for c, idx in spy.calls:  # 150 stored in slots 0..149: the newest min(c, 150) are 150 - c .. 149
        lo = 150 - min(c, 150)
        assert idx.min() >= lo and idx.max() <= 149
    assert spy.calls[2][1].min() >= 140 and spy.calls[1][1].min() >= 134


def test_the_progress_is_read_from_beta_and_anneals_eta():
    L, spy = _setup({"enabled": True, "eta0": 0.99, "burst": 4, "c_min": 10})
    beta = L.cfg.replay.beta_at(0.5)  # eta = 0.995: 200, floor(200 * 0.995^250) = 57, 16, 10
    assert [int(L.update(spy, beta)["ere_window"][0]) for _ in range(4)] == [200, 57, 16, 10]
    M, spy2 = _setup({"enabled": True, "eta0": 0.99, "burst": 4, "c_min": 10, "anneal": False})
    assert [int(M.update(spy2, beta)["ere_window"][0]) for _ in range(4)] == [200, 16, 10, 10]


def test_without_ere_the_plain_sample_is_drawn_and_no_window_reported():
    L, spy = _setup({})
    stats = L.update(spy.buf, 0.4)
    assert "ere_window" not in stats and not spy.calls


def test_ere_refuses_a_buffer_without_recent_sampling():
    from .conftest import FakeBuffer, random_batch

    L = Learner(make_preset("maddpg", batch_size=8, hidden=8, ere={"enabled": True}), NAV, 2, 0)
    with pytest.raises(ValueError, match=r"learner\.ere: the buffer \(FakeBuffer\) has no sample_recent"):
        L.update(FakeBuffer(random_batch(NAV, 2, 8)))
