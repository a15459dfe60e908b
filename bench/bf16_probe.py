"""Where bfloat16 pays on this CPU: one critic's forward and backward in fp32, in the mixed path
(``learner.precision=bf16``: bf16 matmul inputs, float32 elsewhere) and with bf16 activations throughout
the hidden layers, plus the bare ``bmm`` and bias+ReLU of one hidden layer in each dtype.

The shapes are MADDPG navigation's critic update at R = 5 (15 groups x 3072 rows, 69 -> 64 -> 64 -> 1),
one thread. The configurations alternate, so their ratios are measured under the same load.

Usage::

    python bench/bf16_probe.py
"""

from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import torch
from torch import Tensor

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from macph.learner.kernels import mlp_forward_fast, mlp_forward_mixed  # noqa: E402
from macph.learner.networks import init_mlp, run_generators  # noqa: E402

BF16 = torch.bfloat16


def bf16_activations(parts: Sequence[Tensor], params: Sequence[Tensor]) -> Tensor:
    """Hidden activations kept in bf16 (one cast of the input and of each weight), output layer in fp32."""
    n = len(params) // 2
    W0, off, h = params[0], 0, None
    for part in parts:
        p = torch.bmm(part.to(BF16), W0[:, off : off + part.shape[-1]].to(BF16))
        h = p if h is None else h + p
        off += part.shape[-1]
    assert h is not None
    h = h + params[1].to(BF16)
    for layer in range(1, n):
        h = torch.relu(h)
        W, b = params[2 * layer], params[2 * layer + 1]
        h = torch.baddbmm(b, h.float(), W) if layer == n - 1 else torch.bmm(h, W.to(BF16)) + b.to(BF16)
    return h


def timed(fn: Callable[[], None], reps: int) -> list[float]:
    out = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        out.append(1e3 * (time.perf_counter() - t))
    return out


def main() -> None:
    torch.set_num_threads(1)
    params = init_mlp([69, 64, 64, 1], (1, 5, 3), run_generators(0, 5, 0))
    for p in params:
        p.requires_grad_(True)
    x = (torch.randn(15, 3072, 54), torch.randn(15, 3072, 15))
    forwards = {
        "fp32": lambda: mlp_forward_fast(x, params, "relu"),
        "mixed (learner.precision=bf16)": lambda: mlp_forward_mixed(x, params, "relu", BF16),
        "bf16 activations": lambda: bf16_activations(x, params),
    }

    def step(f: Callable[[], Tensor]) -> Callable[[], None]:
        def run() -> None:
            f().square().mean().backward()
            for p in params:
                p.grad = None

        return run

    times: dict[str, list[float]] = {k: [] for k in forwards}
    for _ in range(12):
        for k, f in forwards.items():
            times[k] += timed(step(f), 1)
    print("critic forward + backward, 15 x 3072 rows, one thread (ms):")
    for k, v in times.items():
        print(f"  {k:<32} min {min(v):6.1f}  median {statistics.median(v):6.1f}")
    ref = mlp_forward_fast(x, params, "relu").detach()
    err = float((bf16_activations(x, params).detach() - ref).abs().max() / ref.abs().max())
    print(f"  bf16 activations: largest error {err:.2%} of the largest |Q|")
    print("one hidden layer's pieces, [15, 3072, 64] (ms):")
    for dt in (torch.float32, BF16):
        a, w, z = torch.randn(15, 3072, 64).to(dt), torch.randn(15, 64, 64).to(dt), torch.randn(15, 3072, 64).to(dt)
        mm = timed(lambda a=a, w=w: torch.bmm(a, w), 30)
        ew = timed(lambda z=z: torch.relu(z + z), 30)
        print(f"  {str(dt):<16} bmm min {min(mm):.2f}  bias+ReLU min {min(ew):.2f}")


if __name__ == "__main__":
    main()
