"""Real subprocesses: Ctrl-C and SIGKILL leave a readable run directory that --resume continues."""

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from macph.experiments.records import load_record
from macph.training.checkpoint import load_checkpoint

from .conftest import TINY

EPISODES = 300


def _cmd(out, *extra):
    sets = [f"--set={k}={v}" for k, v in {**TINY, "checkpoint_every": 5}.items()]
    return [
        sys.executable,
        "-m",
        "macph.cli",
        "train",
        "--preset",
        "mac",
        "--scenario",
        "navigation",
        "--runs",
        "2",
        "--episodes",
        str(EPISODES),
        "--out",
        str(out),
        "--no-progress",
        *sets,
        *extra,
    ]


def _start_and_wait_for_checkpoint(out, min_episode=10, timeout=120):
    proc = subprocess.Popen(_cmd(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + timeout
    while time.time() < deadline:
        ck = out / "checkpoint.pt"
        if ck.exists():
            try:
                if load_checkpoint(ck)[0]["loop"]["episode"] >= min_episode:
                    return proc
            except Exception:  # noqa: BLE001 - being replaced right now
                pass
        if proc.poll() is not None:
            pytest.fail(f"training ended early: {proc.stderr.read().decode()}")
        time.sleep(0.05)
    proc.kill()
    pytest.fail("no checkpoint in time")


def _resume(out):
    res = subprocess.run(
        [sys.executable, "-m", "macph.cli", "train", "--resume", str(out), "--no-progress"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    return res


def test_sigkill_at_any_moment_leaves_a_resumable_run(tmp_path):
    out = tmp_path / "run"
    proc = _start_and_wait_for_checkpoint(out)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    # readable: the record and the checkpoint agree up to the last checkpoint
    state, used = load_checkpoint(out / "checkpoint.pt")
    done = state["loop"]["episode"]
    rec = load_record(out)
    assert 0 < rec.returns.shape[1] <= done
    np.testing.assert_array_equal(rec.returns, state["returns"][:, : rec.returns.shape[1]])
    _resume(out)
    final = load_record(out)
    assert final.returns.shape == (2, EPISODES) and np.isfinite(final.returns).all()
    np.testing.assert_array_equal(final.returns[:, :done], state["returns"])


def test_ctrl_c_checkpoints_and_resume_continues(tmp_path):
    out = tmp_path / "run"
    proc = _start_and_wait_for_checkpoint(out)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err.decode()
    assert b"--resume" in err
    meta = json.loads((out / "meta.json").read_text())
    assert meta["status"] == "interrupted"
    state, _ = load_checkpoint(out / "checkpoint.pt")
    stopped = state["loop"]["episode"]
    before = load_record(out).returns
    assert before.shape == (2, stopped)  # the interrupt checkpoint and the record agree exactly
    _resume(out)
    after = load_record(out).returns
    assert after.shape == (2, EPISODES)
    np.testing.assert_array_equal(after[:, :stopped], before)
    assert json.loads((out / "meta.json").read_text())["status"] == "done"
