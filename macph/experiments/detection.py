"""The change detector offline, on recorded team returns: its calibration on stationary training and its alarms on
the non-stationary records (docs/readings.md, "The change detector").

``python -m macph.experiments.detection calibrate results/scale1`` reads every stationary run of the paper's
Tables 2-3 (navigation 25 runs × 60,000 episodes, communication 25 × 30,000), runs the detector with no threshold
and takes each run's largest excursion (M − m)/σ after arming; the threshold is the pre-registered rule
``ceil(1.5 × the largest excursion over both scenarios)``. ``... evaluate results/scale1 --threshold λ`` replays the
detector on every finished record of the change suite and of Tables 4-5 (warm learners: no response, so their
returns up to the first alarm are what an online detector would see) and reports false alarms before the first
change and each change's detection delay. Both write JSON under ``results/detection/``.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from macph.adapt.config import DetectConfig
from macph.adapt.detect import PageHinkley
from macph.experiments.records import RunRecord, find_records, load_finished

__all__ = ["alarms", "excursions", "calibrate", "evaluate", "CALIBRATION_MARGIN"]

CALIBRATION_MARGIN = 1.5
"""The threshold is this times the largest excursion seen in stationary training (pre-registered)."""
STATIONARY = ("table2", "table3")
"""The protocols whose runs never change world: the calibration set."""
CHANGING = ("suite-navigation", "suite-communication", "table4", "table5")
"""The protocols whose runs change world at told points: the evaluation set."""


def excursions(returns: np.ndarray, cfg: DetectConfig) -> np.ndarray:
    """``[R]``: each run's largest (M − m)/σ after arming, with no alarm (NaN-free rows only)."""
    det = PageHinkley(replace(cfg, threshold=math.inf), returns.shape[0])
    best = np.full(returns.shape[0], -np.inf)
    for t in range(returns.shape[1]):
        det.observe(returns[:, t])
        s = det.statistic()
        best = np.where(np.isfinite(s), np.maximum(best, s), best)
    return best


def alarms(returns: np.ndarray, cfg: DetectConfig) -> list[list[int]]:
    """Per run, the episodes (0-based, the episode the alarm follows) at which the detector alarms; it restarts
    after each alarm."""
    det = PageHinkley(cfg, returns.shape[0])
    out: list[list[int]] = [[] for _ in range(returns.shape[0])]
    for t in range(returns.shape[1]):
        for r in np.flatnonzero(det.observe(returns[:, t])):
            out[r].append(t)
    return out


def _records(root: Path, protocols: tuple[str, ...]) -> list[RunRecord]:
    recs = []
    for proto in protocols:
        for d in find_records(root / proto):
            rec = load_finished(d)
            if rec is not None:
                recs.append(rec)
    return recs


def calibrate(root: Path, cfg: DetectConfig) -> dict[str, Any]:
    rows: list[dict[str, Any]] = []
    for rec in _records(root, STATIONARY):
        ret = np.asarray(rec.returns, dtype=np.float64)
        ex = excursions(ret, cfg)
        rows.append(
            {
                "path": str(rec.path),
                "runs": int(ret.shape[0]),
                "episodes": int(ret.shape[1]),
                "max_excursion_per_run": [round(float(x), 3) for x in ex],
            }
        )
    worst = max(max(r["max_excursion_per_run"]) for r in rows)
    return {
        "rule": f"threshold = ceil({CALIBRATION_MARGIN} x the largest excursion over the stationary runs)",
        "detector": {k: getattr(cfg, k) for k in ("kind", "block", "calibrate_from", "arm_at", "drift")},
        "largest_excursion": worst,
        "threshold": float(math.ceil(CALIBRATION_MARGIN * worst)),
        "runs": sum(r["runs"] for r in rows),
        "records": rows,
    }


def evaluate(root: Path, cfg: DetectConfig) -> dict[str, Any]:
    rows = []
    for rec in _records(root, CHANGING):
        ret = np.asarray(rec.returns, dtype=np.float64)
        cps = list(rec.change_points)
        if not cps:
            continue
        al = alarms(ret, cfg)
        runs = []
        for a in al:
            false = [t for t in a if t < cps[0]]
            delays = []
            for k, c in enumerate(cps):
                end = cps[k + 1] if k + 1 < len(cps) else ret.shape[1]
                hit = [t - c for t in a if c <= t < end]
                delays.append(hit[0] if hit else None)
            runs.append({"false_alarms": false, "delays": delays, "alarms": a})
        rows.append({"path": str(rec.path), "change_points": cps, "runs": runs})
    return {
        "detector": {k: getattr(cfg, k) for k in ("kind", "block", "calibrate_from", "arm_at", "drift", "threshold")},
        "records": rows,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m macph.experiments.detection", description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("calibrate", "evaluate"))
    ap.add_argument("root", help="a results folder holding the protocols (results/scale1)")
    ap.add_argument("--threshold", type=float, default=None, help="evaluate: λ (default: DetectConfig's)")
    ap.add_argument("--out", default=None, help="JSON to write (default: results/detection/<what>.json)")
    a = ap.parse_args(argv)
    root = Path(a.root)
    if not root.is_dir():
        ap.error(f"{root} is not a folder")
    cfg = DetectConfig() if a.threshold is None else DetectConfig(threshold=a.threshold)
    got = calibrate(root, cfg) if a.what == "calibrate" else evaluate(root, cfg)
    out = Path(a.out or f"results/detection/{a.what}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(got, indent=1) + "\n")
    if a.what == "calibrate":
        print(
            f"largest excursion {got['largest_excursion']:.2f} over {got['runs']} runs: threshold {got['threshold']:.0f}"
        )
    else:
        print(summary(got))
    return 0


def summary(got: dict[str, Any]) -> str:
    """One line per record: false alarms before the first change, and each change's delays over runs."""
    lines = []
    for r in got["records"]:
        runs = r["runs"]
        false = sum(len(x["false_alarms"]) for x in runs)
        parts = []
        for k in range(len(r["change_points"])):
            d = [x["delays"][k] for x in runs]
            hit = [v for v in d if v is not None]
            med = f"median {np.median(hit):.0f}" if hit else "-"
            parts.append(f"change {k + 1}: {len(hit)}/{len(d)} detected, {med}, max {max(hit) if hit else '-'}")
        lines.append(f"{Path(r['path']).name}: false alarms {false}; " + "; ".join(parts))
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
