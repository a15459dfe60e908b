"""Losses and action distributions against hand-computed values."""

from __future__ import annotations

import math

import pytest
import torch

from macph.learner.losses import add_target_noise, critic_loss, gumbel_softmax, head_softmax, huber, mse

TD = torch.tensor([0.5, -2.0, 1.0, 3.0])


def test_huber_hand_values():
    # ½δ² inside Δ = 1, Δ(|δ| − ½Δ) outside (paper Eq. 15)
    assert torch.allclose(huber(TD, 1.0), torch.tensor([0.125, 1.5, 0.5, 2.5]))
    # Δ = 2: 0.5 → 0.125, −2 → ½·4 = 2, 1 → 0.5, 3 → 2·(3 − 1) = 4
    assert torch.allclose(huber(TD, 2.0), torch.tensor([0.125, 2.0, 0.5, 4.0]))


def test_huber_matches_torch_and_gradient():
    x = torch.linspace(-4, 4, 81, requires_grad=True)
    assert torch.allclose(
        huber(x, 1.5), torch.nn.functional.huber_loss(x, torch.zeros(81), reduction="none", delta=1.5)
    )
    huber(x, 1.0).sum().backward()
    assert torch.allclose(x.grad, x.detach().clamp(-1, 1), atol=1e-6)  # δ inside, ±Δ outside


def test_mse_hand_values():
    assert torch.allclose(mse(TD), torch.tensor([0.25, 4.0, 1.0, 9.0]))


def test_critic_loss_is_weighted_batch_mean():
    w = torch.tensor([1.0, 0.5, 0.0, 2.0])
    assert critic_loss("mse", TD, w).item() == pytest.approx((0.25 + 2.0 + 0.0 + 18.0) / 4)
    assert critic_loss("huber", TD, w, 1.0).item() == pytest.approx((0.125 + 0.75 + 0.0 + 5.0) / 4)
    # one value per leading group
    two = critic_loss("mse", torch.stack([TD, 2 * TD]), torch.ones(2, 4))
    assert two.shape == (2,) and torch.allclose(two, torch.tensor([14.25 / 4, 57.0 / 4]))


def test_critic_loss_checks():
    with pytest.raises(ValueError, match="shapes differ"):
        critic_loss("mse", TD, torch.ones(4, 1))
    with pytest.raises(ValueError, match="kind"):
        critic_loss("l1", TD, torch.ones(4))
    with pytest.raises(ValueError, match="delta"):
        huber(TD, 0.0)


def test_gumbel_softmax_hand_value():
    # u = e^-1 and e^-e give −log u = 1 and e, log of that = 0 and 1: softmax([0, −1])
    logits = torch.zeros(2)
    u = torch.tensor([math.exp(-1.0), math.exp(-math.e)])
    p = 1 / (1 + math.exp(-1.0))
    assert torch.allclose(gumbel_softmax(logits, (2,), u), torch.tensor([p, 1 - p]))


@pytest.mark.parametrize("heads", [(5,), (5, 10)])
def test_gumbel_softmax_rows_sum_to_one_per_head(heads):
    g = torch.Generator().manual_seed(0)
    logits = 3 * torch.randn(4, 7, sum(heads), generator=g)
    s = gumbel_softmax(logits, heads, torch.rand(logits.shape, generator=g))
    assert (s >= 0).all()
    for part in torch.split(s, list(heads), dim=-1):
        assert torch.allclose(part.sum(-1), torch.ones(4, 7))
    # it is a sample, not the mode
    assert not torch.allclose(s, head_softmax(logits, heads))


def test_gumbel_softmax_survives_u_zero():
    s = gumbel_softmax(torch.zeros(3), (3,), torch.tensor([0.0, 0.5, 0.5]))
    assert torch.isfinite(s).all() and s.sum().item() == pytest.approx(1.0)


def test_head_softmax_per_head():
    x = torch.tensor([0.0, 0.0, 1.0, 1.0, 1.0])
    assert torch.allclose(head_softmax(x, (2, 3)), torch.tensor([0.5, 0.5, 1 / 3, 1 / 3, 1 / 3]))
    with pytest.raises(ValueError, match="heads"):
        head_softmax(x, (2, 2))


def test_target_noise_is_clipped_and_off_at_zero():
    a = torch.zeros(1000, 5)
    eps = torch.randn(1000, 5, generator=torch.Generator().manual_seed(1))
    n = add_target_noise(a, 10.0, 0.5, eps)
    assert n.abs().max().item() == pytest.approx(0.5)  # std 10 ⇒ almost all clipped
    assert add_target_noise(a, 0.0, 0.5, eps) is a
    small = add_target_noise(a, 0.2, 0.5, eps)
    assert 0.15 < small.std().item() < 0.25 and small.abs().max() <= 0.5
    # hand value: ε = (0.5, −4, 1) at std 0.2 is (0.1, −0.8 → −0.5, 0.2) after the ±0.5 clip
    out = add_target_noise(torch.ones(3), 0.2, 0.5, torch.tensor([0.5, -4.0, 1.0]))
    assert torch.allclose(out, torch.tensor([1.1, 0.5, 1.2]))


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=60, deadline=None)
@given(x=st.floats(-50, 50), delta=st.floats(0.05, 5.0))
def test_huber_properties(x, delta):
    t = torch.tensor([x, -x], dtype=torch.float64)
    h = huber(t, delta)
    assert h[0] == h[1] and h[0] >= 0  # symmetric, non-negative
    assert h[0] <= 0.5 * x * x + 1e-9  # never above ½δ²
    if abs(x) > delta:
        assert abs(h[0].item() - delta * (abs(x) - 0.5 * delta)) < 1e-9
    else:
        assert abs(h[0].item() - 0.5 * x * x) < 1e-9
