"""The speed kernels equal their plain references (values and gradients)."""

from __future__ import annotations

import pytest
import torch

from macph.learner.kernels import (
    CHUNK_ROWS,
    SMALL,
    bias_act,
    mlp_forward_fast,
    mlp_forward_mixed,
    mlp_forward_reference,
    softmax_last,
    softmax_last_reference,
)
from macph.learner.networks import init_mlp, layer_sizes, run_generators


def _params(in_dim: int, out_dim: int, G: int = 6, seed: int = 0) -> list[torch.Tensor]:
    params = init_mlp(layer_sizes(in_dim, out_dim, 16, 2), (1, G, 1), run_generators(seed, G, 0))
    gen = torch.Generator().manual_seed(seed + 1)
    for p in params[1::2]:  # non-zero biases, so the bias path is exercised
        p.copy_(torch.randn(p.shape, generator=gen) * 0.1)
    return params


@pytest.mark.parametrize("rows", [4, 2 * SMALL])
@pytest.mark.parametrize("scaled", [False, True])
def test_softmax_last_equals_torch_softmax(rows: int, scaled: bool) -> None:
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(rows, 5, generator=gen) * 3
    scale = torch.rand(rows, 5, generator=gen) + 0.1 if scaled else None
    out, ref = softmax_last(x, scale), softmax_last_reference(x, scale)
    if x.numel() <= SMALL:
        assert torch.equal(out, ref)  # the same call
    else:
        torch.testing.assert_close(out, ref, rtol=1e-6, atol=1e-7)
    xg = x.clone().requires_grad_(True)
    xr = x.clone().requires_grad_(True)
    w = torch.randn(rows, 5, generator=gen)
    (softmax_last(xg, scale) * w).sum().backward()
    (softmax_last_reference(xr, scale) * w).sum().backward()
    torch.testing.assert_close(xg.grad, xr.grad, rtol=1e-5, atol=2e-6)  # float32 cancellation in the sums


def test_fused_bias_relu_is_bit_identical_with_the_same_gradients() -> None:
    gen = torch.Generator().manual_seed(0)
    z0, b0 = torch.randn(3, 50, 8, generator=gen), torch.randn(3, 1, 8, generator=gen)
    z, b = z0.clone().requires_grad_(True), b0.clone().requires_grad_(True)
    zr, br = z0.clone().requires_grad_(True), b0.clone().requires_grad_(True)
    out = bias_act(z * 1.0, b, "relu")  # * 1.0: in place on a non-leaf, as in the forward pass
    ref = torch.relu(zr + br)
    assert torch.equal(out, ref)
    g = torch.randn(out.shape, generator=gen)
    (out * g).sum().backward()
    (ref * g).sum().backward()
    assert torch.equal(z.grad, zr.grad) and torch.equal(b.grad, br.grad)


@pytest.mark.parametrize("rows", [3, 64, 100, 2 * CHUNK_ROWS + 7])
@pytest.mark.parametrize("two_parts", [False, True])
@pytest.mark.parametrize("grad", [False, True])
def test_mlp_forward_fast_equals_the_plain_forward(rows: int, two_parts: bool, grad: bool) -> None:
    gen = torch.Generator().manual_seed(rows)
    params = _params(9, 4)
    x = torch.randn(6, rows, 9, generator=gen)
    parts = (x[..., :6], x[..., 6:]) if two_parts else (x,)
    if grad:
        for p in params:
            p.requires_grad_(True)
    out = mlp_forward_fast(parts, params, "relu")
    ref = mlp_forward_reference(parts, params, "relu")
    torch.testing.assert_close(out, ref, rtol=1e-5, atol=1e-6)
    if grad:
        g = torch.randn(out.shape, generator=gen)
        got = torch.autograd.grad((out * g).sum(), params)
        want = torch.autograd.grad((ref * g).sum(), params)
        for a, b in zip(got, want):
            torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)


def test_row_chunks_are_bit_identical_to_the_whole_batch() -> None:
    params = _params(9, 4)
    x = torch.randn(6, 3 * CHUNK_ROWS, 9, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        chunked = mlp_forward_fast((x,), params, "relu")  # no autograd: chunk by chunk
    whole = mlp_forward_fast((x.requires_grad_(True),), params, "relu")  # autograd: whole batch
    assert torch.equal(chunked, whole.detach())


def test_mixed_precision_forward_is_close_to_float32() -> None:
    params = _params(9, 4)
    x = torch.randn(6, 128, 9, generator=torch.Generator().manual_seed(0))
    out = mlp_forward_mixed((x,), params, "relu", torch.bfloat16)
    ref = mlp_forward_reference((x,), params, "relu")
    assert out.dtype == torch.float32
    torch.testing.assert_close(out, ref, rtol=3e-2, atol=3e-2)  # bfloat16 has an 8-bit mantissa
