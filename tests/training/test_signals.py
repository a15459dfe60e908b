"""SIGTERM is handled like Ctrl-C, and a second signal never leaves a broken checkpoint or a temporary file.

Real subprocesses get SIGTERM / SIGINT at random moments (one signal, or two a few milliseconds apart); after
each, the run directory holds no temporary file and a valid checkpoint (or none yet), and a resume ends bit for
bit where the uninterrupted training ends (save_buffers=true). The default suite draws a few moments; the
``slow`` marker runs many. In-process tests put the second signal inside the checkpoint's write and inside its
renames."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from macph import rundir
from macph.experiments.records import load_record
from macph.rundir import has_checkpoint
from macph.training import run_training
from macph.training.checkpoint import load_checkpoint
from macph.training.state import StopNow

from .conftest import TINY

ROOT = Path(__file__).resolve().parents[2]
EPISODES = 60
OVER = {**TINY, "checkpoint_every": 5, "eval_every": 5, "save_buffers": True}


def _cmd(out: Path) -> list[str]:
    sets = [f"--set={k}={v}" for k, v in OVER.items()]
    return [
        sys.executable,
        "-m",
        "macph.cli",
        "train",
        "--preset",
        "mac",
        "--runs",
        "2",
        "--episodes",
        str(EPISODES),
    ] + [
        "--out",
        str(out),
        "--no-progress",
        *sets,
    ]


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def _temp_files(root: Path) -> list[Path]:
    return [p for p in root.rglob(".*") if rundir.is_temp_file(p)]


def _finish(out: Path) -> None:
    """Continue (or, with no checkpoint yet, start again) to the end, in this process."""
    if has_checkpoint(out):
        status, _ = run_training(resume=out, progress=False)
    else:
        status, _ = run_training(
            "mac", "navigation", runs=2, episodes=EPISODES, overrides=OVER, out=out, progress=False
        )
    assert status == "done"


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> np.ndarray:
    out = tmp_path_factory.mktemp("sig") / "straight"
    status, _ = run_training("mac", "navigation", runs=2, episodes=EPISODES, overrides=OVER, out=out, progress=False)
    assert status == "done"
    return load_record(out).returns.copy()


def _interrupt(out: Path, rng: random.Random) -> tuple[int, str, list[int]]:
    """Start a training, send one or two signals at a random moment after its run directory exists."""
    proc = subprocess.Popen(_cmd(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=_env(), cwd=ROOT)
    deadline = time.time() + 120
    while not (out / "config.yaml").exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.01)
    time.sleep(rng.uniform(0.0, 1.5))
    sigs = [rng.choice([signal.SIGTERM, signal.SIGINT]) for _ in range(rng.choice([1, 2]))]
    for k, sig in enumerate(sigs):
        if k:
            time.sleep(rng.uniform(0.0, 0.03))
        if proc.poll() is None:
            proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err.decode(), sigs


def _check_interrupted(out: Path, rc: int, err: str, sigs: list[int], reference: np.ndarray) -> None:
    lines = [line for line in err.splitlines() if line.strip()]
    if rc == 0:  # it finished before the signal
        assert load_record(out).returns.shape == reference.shape
    else:
        assert rc in {128 + s for s in sigs}, (rc, sigs, err)
        assert len(lines) == 1 and "Traceback" not in err, err
        assert "interrupted" in lines[0], err
    assert not _temp_files(out), _temp_files(out)
    if has_checkpoint(out):
        load_checkpoint(out / "checkpoint.pt")  # valid: the latest, or .prev
    _finish(out)
    np.testing.assert_array_equal(load_record(out).returns, reference)


def test_sigterm_checkpoints_at_the_episode_boundary_and_exits_143(tmp_path, reference):
    out = tmp_path / "run"
    proc = subprocess.Popen(_cmd(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=_env(), cwd=ROOT)
    deadline = time.time() + 120
    while not (out / "checkpoint.pt").exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    text = err.decode()
    assert proc.returncode == 143, text
    lines = [line for line in text.splitlines() if line.strip()]
    assert len(lines) == 1 and "interrupted (SIGTERM) at episode" in lines[0] and "--resume" in lines[0], text
    state, _ = load_checkpoint(out / "checkpoint.pt")
    assert load_record(out).returns.shape[1] == state["loop"]["episode"]  # the stop's own checkpoint
    assert not _temp_files(out)
    _finish(out)
    np.testing.assert_array_equal(load_record(out).returns, reference)


@pytest.mark.parametrize("seed", range(2))
def test_signals_at_random_moments_resume_bit_identically(tmp_path, reference, seed):
    rng = random.Random(seed)
    out = tmp_path / "run"
    _check_interrupted(out, *_interrupt(out, rng), reference)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(100, 130))
def test_signals_at_random_moments_many_times(tmp_path, reference, seed):
    rng = random.Random(seed)
    out = tmp_path / "run"
    _check_interrupted(out, *_interrupt(out, rng), reference)


def _tiny_trainer(out: Path):  # noqa: ANN202
    from macph.training.config import build_config
    from macph.training.loop import Trainer

    cfg = build_config("mac", "navigation", overrides={**OVER, "runs": 2, "episodes": EPISODES})
    return Trainer(cfg, out, progress=False, log=lambda msg: None)


def test_a_second_signal_inside_the_checkpoint_write_keeps_the_previous_checkpoint(tmp_path, monkeypatch, reference):
    import macph.training.checkpoint as ck

    out = tmp_path / "run"
    trainer = _tiny_trainer(out)
    real_after, real_write = trainer._after_episode, ck._HashingWriter.write
    writes = []

    def after(bar):  # noqa: ANN001, ANN202 - the first SIGTERM in episode 7, between two checkpoints
        real_after(bar)
        if trainer.state.episode == 7:
            os.kill(os.getpid(), signal.SIGTERM)

    def write(self, data):  # noqa: ANN001, ANN202 - the second one in the middle of the stop's checkpoint
        if trainer._stop is not None:
            writes.append(len(data))
        if len(writes) == 3:
            os.kill(os.getpid(), signal.SIGTERM)
        return real_write(self, data)

    monkeypatch.setattr(trainer, "_after_episode", after)
    monkeypatch.setattr(ck._HashingWriter, "write", write)
    with pytest.raises(StopNow):
        trainer.train()
    monkeypatch.setattr(ck._HashingWriter, "write", real_write)
    assert not _temp_files(out)
    state, used = load_checkpoint(out / "checkpoint.pt")
    assert used.name == "checkpoint.pt" and state["loop"]["episode"] == 5  # the previous one, whole
    _finish(out)
    np.testing.assert_array_equal(load_record(out).returns, reference)


def test_a_second_signal_during_the_renames_waits_until_the_new_checkpoint_is_in_place(tmp_path, monkeypatch):
    import macph.training.checkpoint as ck

    out = tmp_path / "run"
    trainer = _tiny_trainer(out)
    real_replace, real_after = ck.os.replace, trainer._after_episode

    def replace(src, dst):  # noqa: ANN001, ANN202 - the second signal between the two renames
        monkeypatch.setattr(ck.os, "replace", real_replace)
        os.kill(os.getpid(), signal.SIGTERM)
        return real_replace(src, dst)

    def after(bar):  # noqa: ANN001, ANN202 - the first one after episode 9: the stop's checkpoint is episode 9's
        real_after(bar)
        if trainer.state.episode == 9:
            os.kill(os.getpid(), signal.SIGTERM)
            monkeypatch.setattr(ck.os, "replace", replace)

    monkeypatch.setattr(trainer, "_after_episode", after)
    with pytest.raises(StopNow):
        trainer.train()
    assert not _temp_files(out)
    assert load_checkpoint(out / "checkpoint.pt", fallback=False)[0]["loop"]["episode"] == 9
    assert load_checkpoint(out / "checkpoint.pt.prev", fallback=False)[0]["loop"]["episode"] == 5
