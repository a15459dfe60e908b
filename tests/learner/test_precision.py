"""learner.precision=bf16: bfloat16 matmul inputs, float32 everything else; close to fp32, every preset."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from macph.learner import PRESETS, Learner, make_preset
from macph.learner.networks import init_mlp, mlp_forward, run_generators

from .conftest import COMM, NAV, FakeBuffer, random_batch


def test_mixed_forward_is_close_to_fp32_and_keeps_float32_outside_the_matmuls() -> None:
    params = init_mlp([69, 64, 64, 1], (1, 2, 3), run_generators(0, 2, 0))
    x = torch.randn(6, 1024, 69)
    ref = mlp_forward(params, x)
    mixed = mlp_forward(params, x, matmul_dtype=torch.bfloat16)
    assert mixed.dtype == torch.float32
    # bf16 keeps 8 bits of mantissa: relative error of a product ~2^-8, sums of 64-69 terms average it down
    assert (mixed - ref).abs().max() < 0.05 * ref.abs().max()
    assert not torch.equal(mixed, ref)
    small = torch.randn(6, 3, 69)  # acting-sized inputs stay float32 (no gain on the matrix units)
    assert torch.equal(mlp_forward(params, small, matmul_dtype=torch.bfloat16), mlp_forward(params, small))


def test_mixed_forward_gradients_reach_float32_master_weights() -> None:
    params = init_mlp([18, 64, 64, 5], (1, 1, 3), run_generators(0, 1, 0))
    for p in params:
        p.requires_grad_(True)
    mlp_forward(params, torch.randn(3, 256, 18), matmul_dtype=torch.bfloat16).square().mean().backward()
    assert all(p.grad is not None and p.grad.dtype == torch.float32 and torch.isfinite(p.grad).all() for p in params)


@pytest.mark.parametrize("preset", sorted(PRESETS))
@pytest.mark.parametrize("spec", [NAV, COMM], ids=["navigation", "communication"])
def test_every_preset_updates_in_bf16_close_to_fp32(preset: str, spec) -> None:  # noqa: ANN001
    batch = random_batch(spec, 2, 128, seed=3)
    out = {}
    for precision in ("fp32", "bf16"):
        L = Learner(make_preset(preset, batch_size=128, precision=precision, replay={"recent": 8}), spec, 2, 0)
        stats = L.update(FakeBuffer(batch), 0.4)
        assert bool(stats["finite"].all())
        out[precision] = (stats["critic_loss"], [p.detach().clone() for p in L.critic])
    (l32, c32), (l16, c16) = out["fp32"], out["bf16"]
    np.testing.assert_allclose(l16.numpy(), l32.numpy(), rtol=0.1, atol=1e-3)
    # Adam's first step moves each weight by lr·sign(gradient): bf16 may flip the sign of a near-zero
    # gradient (a 2·lr difference), but not of many
    diff = torch.cat([(a - b).abs().reshape(-1) for a, b in zip(c16, c32)])
    assert (diff > 1e-3).float().mean() < 0.03 and diff.max() <= 2.0 * 0.01 + 1e-6


def test_precision_is_validated() -> None:
    with pytest.raises(ValueError, match="precision"):
        make_preset("maddpg", precision="fp16")
