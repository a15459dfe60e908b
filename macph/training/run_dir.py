"""A run directory as a training uses it: claimed (checks and lock), its records and checkpoints.

The format itself (file names, status values, atomic writes, the lock) is :mod:`macph.rundir`'s; this
module adds what needs the training's config: whether a directory may be (re)used for a config, the
``meta.json`` record, and checkpoints whose embedded config must be the run the directory records.
"""

from __future__ import annotations

import io
import json
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np
import torch

import macph
from macph.configs import ConfigError, from_dict
from macph.learner import LearnerConfig
from macph.metrics.teams import default_agent_names
from macph.outdir import describe, listing, move_aside
from macph.provenance import code_revision, revision_id
from macph.rundir import (
    AGENT_RETURNS,
    CHECKPOINT,
    CHECKPOINT_PREV,
    CONFIG,
    EVALS,
    LOCK,
    META,
    RETURNS,
    RunDirError,
    acquire_lock,
    atomic_write_bytes,
    has_checkpoint,
    remove_stale_temp_files,
)
from macph.training.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from macph.training.config import (
    TrainConfig,
    config_digest,
    dump_config,
    legacy_readings,
    load_config,
    training_identity,
)

__all__ = ["RunDirectory", "SEED_DERIVATION", "OutState", "out_state"]

SEED_DERIVATION = (
    "all randomness derives from base_seed: world w (= run r, or r*E+e with E worlds per run) draws from a "
    "counter-based stream keyed on (base_seed, w); run r's initial networks from a generator keyed on "
    "(base_seed, r); exploration, target-smoothing and replay-sampling noise from generators seeded by "
    "base_seed and drawn with the run axis, so a run's stream also depends on the number of runs"
)
"""How each run's random streams follow from the base seed (recorded in meta.json)."""


def agent_names(n_agents: int, env_info: dict | None = None) -> list[str]:
    """The agents' names: a third-party env's (``describe()["agents"]``), else the built-in ``agent_0 ..``."""
    agents = (env_info or {}).get("agents")
    return [str(a["name"]) for a in agents] if agents else default_agent_names(n_agents)


def _check_out_path(out: Path) -> None:
    """The run directory must be (or become) a directory: not a file, not under a file."""
    if out.exists() and not out.is_dir():
        raise RunDirError(f"--out {out} is a file, not a directory")
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise RunDirError(f"--out {out} lies under {parent}, which is a file")
            break


class OutState:
    """What a would-be run directory holds (:func:`out_state`)."""

    NEW = "new"
    """Nothing there yet."""
    EMPTY = "empty"
    """An empty folder (a lock and temporary files of killed writers do not count)."""
    THIS_RUN = "this run"
    """This run's config.yaml, no checkpoint: it stopped (or was cut) before one; it starts again."""
    THIS_RUN_CHECKPOINT = "this run, checkpointed"
    """This run with a checkpoint: continue it with --resume."""
    OTHER_RUN = "another run"
    """A config.yaml of a different (or unreadable) run."""
    FOREIGN = "not a run"
    """Files, but no config.yaml: not the project's."""


def out_state(out: Path, cfg: TrainConfig) -> str:
    """What ``out`` holds for a training of ``cfg`` (an :class:`OutState` value); writes nothing."""
    if not out.exists():
        return OutState.NEW
    if not listing(out):
        return OutState.EMPTY
    cfg_path = out / CONFIG
    if not cfg_path.is_file():
        return OutState.FOREIGN
    try:
        existing = load_config(cfg_path)
    except ConfigError:
        return OutState.OTHER_RUN
    if training_identity(existing) != training_identity(cfg):
        return OutState.OTHER_RUN
    return OutState.THIS_RUN_CHECKPOINT if has_checkpoint(out) else OutState.THIS_RUN


def recorded_episodes(out: Path) -> int | None:
    """Episodes ``out/returns.npy`` records (None: no such file; -1: unreadable)."""
    path = out / RETURNS
    if not path.exists():
        return None
    try:
        arr = np.load(path, mmap_mode="r", allow_pickle=False)
        return int(arr.shape[1]) if arr.ndim == 2 else -1
    except (OSError, ValueError, EOFError):
        return -1


def _differences(a: dict, b: dict, prefix: str = "") -> list[tuple[str, Any, Any]]:
    """Dotted keys where two nested dicts differ, with both values."""
    out = []
    for k in sorted(set(a) | set(b)):
        x, y = a.get(k), b.get(k)
        if isinstance(x, dict) and isinstance(y, dict):
            out += _differences(x, y, f"{prefix}{k}.")
        elif x != y:
            out.append((f"{prefix}{k}", x, y))
    return out


class RunDirectory:
    """The run directory ``out`` of a training of ``cfg`` (``readonly``: restore only, never write)."""

    def __init__(self, out: Path, cfg: TrainConfig, log: Callable[[str], None], lock: bool, readonly: bool) -> None:
        self.out, self.cfg, self.log, self.readonly = Path(out), cfg, log, readonly
        self._want_lock = lock and not readonly
        self._lock: IO[str] | None = None
        """The open ``.lock`` file while the lock is held (:func:`macph.rundir.acquire_lock`)."""

    def claim(self, resume: bool, overwrite: bool) -> bool:
        """Check and claim the directory; returns whether there is a checkpoint to restore.

        ``out`` must be new, empty or this run's (its config.yaml records this run); anything else is refused
        naming what is there, unless ``overwrite``, which moves the old contents to a dated sibling
        (:func:`macph.outdir.move_aside`). A directory that holds this run but no checkpoint starts it from
        scratch with a note (so does ``resume`` there); records it holds from an earlier start (a
        ``returns.npy`` whose checkpoints are gone) are moved aside first, never deleted."""
        _check_out_path(self.out)
        cfg_path = self.out / CONFIG
        if resume and has_checkpoint(self.out):
            self._take_lock()
            self._clean()
            return True
        if resume and not cfg_path.exists():
            raise RunDirError(f"--resume: {self.out} holds no run to resume (no config.yaml)")
        if self.readonly:
            raise RunDirError(f"{self.out} holds no checkpoint yet")
        state = OutState.THIS_RUN if resume else out_state(self.out, self.cfg)
        if not overwrite:
            self._refuse(state)
        try:
            self.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RunDirError(f"cannot create the run directory {self.out}: {exc.strerror}") from None
        self._take_lock()
        if state != OutState.FOREIGN:  # the project's own folder: its stale temporary files go first
            self._clean()
        if overwrite and state not in (OutState.NEW, OutState.EMPTY):
            moved = move_aside(self.out, keep=(LOCK,))
            self.log(f"note: --overwrite: moved the previous contents of {self.out} to {moved}")
        elif state == OutState.THIS_RUN:
            self._restart(resume)
        self._clean()
        atomic_write_bytes(cfg_path, dump_config(self.cfg).encode())
        return False

    def _refuse(self, state: str) -> None:
        """Raise the refusal of a training into a directory in ``state`` without ``--overwrite`` (if any)."""
        if state == OutState.OTHER_RUN:
            raise RunDirError(
                f"{self.out} already holds a different run; pass --overwrite to move it to a dated sibling "
                f"or --resume to continue it"
            )
        if state == OutState.THIS_RUN_CHECKPOINT:
            raise RunDirError(f"{self.out} already holds this run; use --resume to continue it or --overwrite")
        if state == OutState.FOREIGN:
            raise RunDirError(
                f"--out {self.out} is not empty and holds no run ({describe(listing(self.out))}); train into a "
                f"new or empty folder, or pass --overwrite to move its contents to a dated sibling "
                f"({self.out.name}.old-<date>)"
            )

    def _restart(self, resume: bool) -> None:
        """Start this run again in its own directory, which holds no checkpoint (the lock is held)."""
        episodes = recorded_episodes(self.out)
        why = "--resume: " if resume else ""
        if episodes is None:  # stopped before its first checkpoint: what it wrote is superseded
            self.log(
                f"note: {why}{self.out} has no checkpoint yet (stopped before its first one); starting it from scratch"
            )
            for name in (RETURNS, AGENT_RETURNS, EVALS, META):
                (self.out / name).unlink(missing_ok=True)
            return
        recorded = "unreadable records" if episodes < 0 else f"records of {episodes:,} episodes"
        moved = move_aside(self.out, keep=(LOCK, CONFIG), copy=(CONFIG,))
        self.log(
            f"note: {why}{self.out} holds {recorded} ({RETURNS}) but its checkpoints ({CHECKPOINT}, "
            f"{CHECKPOINT_PREV}) are missing, so it cannot continue: starting it from scratch; the old records "
            f"were moved to {moved}"
        )

    def _take_lock(self) -> None:
        if not self._want_lock:
            return
        self._lock = acquire_lock(self.out)

    def _clean(self) -> None:
        """Remove the temporary files killed writers left (``.<name>.tmp<PID>``): with the lock held, none
        is live, and none blocks this training."""
        if self._lock is not None:
            remove_stale_temp_files(self.out, every=True)

    def release(self) -> None:
        """Give up the lock (also happens when the process ends)."""
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    # ------------------------------------------------------------------ records
    def write_meta(
        self,
        status: str,
        loop: dict,
        failed: dict[int, str],
        spec: Any,
        env_record: dict,
        env_info: dict | None = None,
        update: dict | None = None,
    ) -> None:
        """``update``: how the learner's update runs (compiled or eager, the compile time so far, why it fell
        back), recorded for the speed record; it never identifies the run."""
        meta = {
            "status": status,
            **loop,
            "base_seed": self.cfg.seed,
            "seed_derivation": SEED_DERIVATION,
            "failed_runs": {str(k): v for k, v in failed.items()},
            "spec": {
                "n_agents": spec.n_agents,
                "obs_dim": spec.obs_dim,
                "act_heads": list(spec.act_heads),
                "episode_length": spec.episode_length,
                **({"act_mask": [list(r) for r in spec.act_mask]} if getattr(spec, "act_mask", None) else {}),
            },
            # the agents' names (their teams: macph.metrics.teams), the order of agent_returns.npy's last axis
            "agent_names": agent_names(spec.n_agents, env_info),
            **({"external_env": env_info} if env_info is not None else {}),
            "versions": {
                "macph": macph.__version__,
                "torch": torch.__version__,
                "numpy": np.__version__,
                "python": platform.python_version(),
            },
            **({"update": update} if update is not None else {}),
            "config_digest": config_digest(self.cfg),
            "environment": env_record,
            "updated": time.strftime("%Y-%m-%dT%H:%M:%S"),
        }
        atomic_write_bytes(self.out / META, json.dumps(meta, indent=2).encode())

    def write_returns(self, returns: np.ndarray, agent_returns: np.ndarray | None = None) -> None:
        """``returns.npy`` ``[R, episodes_done]`` and, when given, ``agent_returns.npy`` ``[R, episodes_done, N]``,
        each atomically; the per-agent file first, so a reader never finds it shorter than ``returns.npy``."""
        for name, arr in ((AGENT_RETURNS, agent_returns), (RETURNS, returns)):
            if arr is not None:
                buf = io.BytesIO()
                np.save(buf, np.ascontiguousarray(arr, dtype=np.float32))
                atomic_write_bytes(self.out / name, buf.getvalue())

    def keep_copy_of_checkpoint(self, name: str) -> Path | None:
        """Copy the latest checkpoint to ``name`` (a stopped run's last good state); None if there is none."""
        src = self.out / CHECKPOINT
        if not src.exists():
            return None
        dst = self.out / name
        atomic_write_bytes(dst, src.read_bytes())
        return dst

    # ------------------------------------------------------------------ checkpoints
    def save(self, state: dict) -> None:
        save_checkpoint(self.out / CHECKPOINT, state)

    def load(self) -> dict:
        """The latest usable checkpoint (``.prev`` with a warning), refused unless it is this run."""
        try:
            state, used = load_checkpoint(self.out / CHECKPOINT)
        except CheckpointError as exc:
            raise RunDirError(str(exc)) from None
        if used.name != CHECKPOINT:
            self.log(f"warning: latest checkpoint unusable; using the previous one ({used.name})")
        self._check_identity(state.get("config"), used)
        self._note_revision(state)
        return state

    def _note_revision(self, state: dict) -> None:
        """A training that continues under another code revision than its checkpoint was written under: the
        change joins the counters' ``revisions`` (``meta.json`` records them, as ``inexact_resumes``). A restore
        only (eval, render) and a finished run that trains nothing more record none."""
        loop = state.get("loop")
        if self.readonly or not isinstance(loop, dict) or int(loop.get("episode", 0)) >= self.cfg.episodes:
            return
        was, now = revision_id(state.get("code")), revision_id(code_revision())
        if was != now:
            revisions = list(loop.get("revisions") or ())
            revisions.append({"episode": int(loop.get("episode", 0)), "from": was, "to": now})
            state["loop"] = {**loop, "revisions": revisions}
            self.log(
                f"note: resuming at episode {loop.get('episode', 0):,} under code revision {now}; the checkpoint "
                f"was written under {was or 'an unrecorded revision'} (meta.json lists it under revisions)"
            )

    def _check_identity(self, saved: dict | None, used: Path) -> None:
        """The checkpoint must hold the run the directory records (``episodes`` may have been extended)."""
        if saved is None:
            return
        try:
            data = dict(saved)
            legacy_readings(data)
            if isinstance(data.get("learner"), dict):
                data["learner"] = from_dict(LearnerConfig, data["learner"], "learner")
            ckpt = from_dict(TrainConfig, data)
        except ConfigError as exc:
            raise RunDirError(f"{used} holds a config this version cannot read: {exc}") from None
        a, b = training_identity(ckpt), training_identity(self.cfg)
        a.pop("episodes", None)
        b.pop("episodes", None)
        if a != b:
            diff = ", ".join(f"{k}: checkpoint {x!r}, config.yaml {y!r}" for k, x, y in _differences(a, b))
            raise RunDirError(
                f"{used} is not the run that {self.out / CONFIG} records ({diff}); "
                f"restore the matching config.yaml or train into another directory"
            )
