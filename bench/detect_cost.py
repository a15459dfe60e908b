"""What the change detector adds to a training's time: its per-episode cost against an episode's.

``python bench/detect_cost.py --runs 10 --episodes 20000`` times :meth:`PageHinkley.observe` over ``episodes``
episodes of ``runs`` runs (synthetic returns; the test's arithmetic does not depend on the values) and reads the
per-episode wall time of a finished job's loop from its ``summary.md`` (``--job``, default the oracle 2×2's
navigation job, 15 runs): the ratio is the detector's share of a training with ``trigger=detector`` outside a
response (a response itself is a few tensor copies, once per alarm)."""

from __future__ import annotations

import argparse
import re
import time
from pathlib import Path

import numpy as np

from macph.adapt.config import DetectConfig
from macph.adapt.detect import PageHinkley


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--episodes", type=int, default=20_000)
    ap.add_argument("--job", default="results/scale1/oracle-navigation/navigation-rot180-maddpg-oracle")
    a = ap.parse_args()
    rng = np.random.default_rng(0)
    x = rng.normal(-70.0, 5.0, (a.episodes, a.runs))
    det = PageHinkley(DetectConfig(), a.runs)
    t0 = time.perf_counter()
    for t in range(a.episodes):
        det.observe(x[t])
    per_episode = (time.perf_counter() - t0) / a.episodes
    text = (Path(a.job) / "summary.md").read_text()
    parts = dict((k, float(v)) for k, v in re.findall(r"(\w+) ([0-9.]+) s \(", text.split("wall clock")[1]))
    import yaml

    episodes = yaml.safe_load((Path(a.job) / "config.yaml").read_text())["episodes"]
    loop = sum(parts.values()) / episodes
    print(f"detector: {per_episode * 1e6:.1f} us per episode ({a.runs} runs)")
    print(f"the job's loop: {loop * 1e3:.1f} ms per episode ({a.job})")
    print(f"ratio: {1 + per_episode / loop:.4f}x")


if __name__ == "__main__":
    main()
