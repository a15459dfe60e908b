"""The run record: what a training run leaves on disk, and how reports read it back.

A run directory (one configuration trained for R runs in lockstep) holds:

``config.yaml``
    The resolved configuration, a YAML mapping. Keys read by :mod:`macph.experiments.report`:

    ============== ======================================================================
    key            meaning
    ============== ======================================================================
    preset         str, required: learner preset, e.g. ``"macph"``, ``"maddpg"``
    scenario       str, required: ``navigation``, ``communication``, ``navigation-ns``, ...
    runs           int, required: R, the number of independent runs (rows of returns.npy)
    episodes       int, required: planned episodes per run
    change_points  list[int], optional, default ``[]``: episodes at which the world changes
    eval_every     int, optional, default 500: cadence of the main learning curve
    fine_every     int, optional: cadence of the zoomed curve / NS convergence and recovery;
                   default: the largest divisor of eval_every that is <= eval_every / 5
                   (100 for 500, the paper's ratio), 1 for eval_every < 5
    window         int, optional: window size M; default: what write_report is given, else the
                   paper's for the context (40 navigation, 20 communication, 10 for Figures 4-5)
    seeds          list[int], optional: one seed per run (``len == runs``); when absent,
                   ``meta.json``'s ``seeds`` is used
    experiment     str, optional: the protocol that produced it (``table2`` ... ``fig5``)
    learner        mapping, optional: the resolved learner config; the report reads the
                   sweep keys ``learner.replay.recent`` (|T|), ``learner.apsn.sigma0`` (σ_0)
                   and ``learner.apsn.sigma_des`` (σ_des)
    ============== ======================================================================

    Other keys are kept and ignored.

``returns.npy``
    float32 ``[R, episodes_done]``: the team return (Σ_t Σ_i r_i,t over the episode) of every
    finished training episode, per run, in episode order. ``episodes_done <= episodes``; a shorter
    array is a run in progress. Rewritten whole and atomically (temp file + ``os.replace``), so a
    reader never sees a half-written file.

``agent_returns.npy`` (optional; records written before it lack it)
    float32 ``[R, episodes_done, N]``: each agent's summed reward over the episode, the reward it learns
    from (with several worlds per run, the mean over them), per run, in episode order; its mean over
    agents is ``returns.npy``. The built-in scenarios (mpe convention) and a third-party env under
    ``reward: team`` give every agent the team reward, so all N equal it there.
    Written atomically just before ``returns.npy``: it may hold more episodes than ``returns.npy``
    while a training writes, never fewer; it is read truncated to ``returns.npy``'s episodes.

``meta.json`` (optional)
    Free-form JSON object (versions, wall time, host, ...). The report reads ``agent_names`` (a list of
    N names, the order of ``agent_returns.npy``'s last axis; else ``external_env.agents[*].name``, else
    ``agent_0 ..``): agents whose names share the part before the last ``_`` are a team
    (:mod:`macph.metrics.teams`), and a run with more than one team gets a per-team table. The code behind
    the run: ``environment.code`` (``{version, commit, dirty}``, :func:`macph.provenance.code_revision`, of the
    last process that wrote the record) and ``revisions`` (``[{episode, from, to}]``: resumes under another
    commit); records written before either lack them (:attr:`RunRecord.code_revisions`).
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import yaml

__all__ = [
    "load_finished",
    "merge_runs",
    "CONFIG_FILE",
    "RETURNS_FILE",
    "AGENT_RETURNS_FILE",
    "META_FILE",
    "DEFAULT_EVAL_EVERY",
    "default_fine_every",
    "RunRecord",
    "write_record",
    "write_returns",
    "load_record",
    "find_records",
    "split_per_run",
]

from macph.buffers.config import PER_RUN_FIELDS  # noqa: E402 - fields that may hold one value per run
from macph.metrics.teams import default_agent_names  # noqa: E402
from macph.provenance import revision_id  # noqa: E402
from macph.rundir import AGENT_RETURNS as AGENT_RETURNS_FILE  # noqa: E402
from macph.rundir import CONFIG as CONFIG_FILE  # noqa: E402 - the run-directory format, one owner
from macph.rundir import META as META_FILE  # noqa: E402
from macph.rundir import RETURNS as RETURNS_FILE  # noqa: E402
from macph.rundir import atomic_write_bytes  # noqa: E402

DEFAULT_EVAL_EVERY = 500
_FINE_RATIO = 5  # the paper: curves every 500 episodes, zoomed views every 100


def default_fine_every(eval_every: int) -> int:
    """Largest divisor of ``eval_every`` that is at most ``eval_every / 5`` (500 -> 100), else 1."""
    return max((d for d in range(1, eval_every // _FINE_RATIO + 1) if eval_every % d == 0), default=1)


_REQUIRED = ("preset", "scenario", "runs", "episodes")


@dataclass(frozen=True, eq=False)
class RunRecord:
    """One run directory, read back. ``returns`` is read-only; ``config``/``meta`` are read-only views."""

    path: Path
    """The run directory."""
    config: Mapping[str, Any]
    """The resolved config (``config.yaml``)."""
    returns: np.ndarray
    """float32 ``[runs, episodes_done]`` team return per run per episode."""
    meta: Mapping[str, Any] = field(default_factory=dict)
    """``meta.json`` contents, empty when absent."""
    agent_returns: np.ndarray | None = None
    """float32 ``[runs, episodes_done, N]`` per-agent returns (read-only), or None: no ``agent_returns.npy``
    (every record written before it was recorded)."""

    @property
    def agent_names(self) -> tuple[str, ...] | None:
        """The N agents' names (``meta.json``'s ``agent_names``, else a third-party env's agents, else
        ``agent_0 ..``), or None when the record has no per-agent returns and meta names none."""
        names = self.meta.get("agent_names")
        if not names:
            agents = (self.meta.get("external_env") or {}).get("agents") or ()
            names = [a.get("name") for a in agents if isinstance(a, Mapping)] if agents else None
        if not names and self.agent_returns is not None:
            names = default_agent_names(int(self.agent_returns.shape[2]))
        return tuple(str(n) for n in names) if names else None

    @property
    def preset(self) -> str:
        return str(self.config["preset"])

    @property
    def scenario(self) -> str:
        return str(self.config["scenario"])

    @property
    def runs(self) -> int:
        return int(self.config["runs"])

    @property
    def episodes(self) -> int:
        """Planned episodes per run."""
        return int(self.config["episodes"])

    @property
    def episodes_done(self) -> int:
        """Episodes actually recorded (``returns.shape[1]``)."""
        return int(self.returns.shape[1])

    @property
    def complete(self) -> bool:
        return self.episodes_done >= self.episodes

    @property
    def change_points(self) -> tuple[int, ...]:
        return tuple(int(c) for c in self.config.get("change_points") or ())

    @property
    def eval_every(self) -> int:
        return int(self.config.get("eval_every", DEFAULT_EVAL_EVERY))

    @property
    def fine_every(self) -> int:
        fine = self.config.get("fine_every")
        return default_fine_every(self.eval_every) if fine is None else int(fine)

    @property
    def window(self) -> int | None:
        """Window size M if the config fixes one, else None (the report picks the paper's)."""
        w = self.config.get("window")
        return None if w is None else int(w)

    @property
    def seeds(self) -> tuple[int, ...]:
        """Per-run seeds from the config or ``meta.json`` if given there (the training loop records
        ``base_seed`` and ``seed_derivation`` instead: every run's streams derive from the one seed)."""
        seeds = self.config.get("seeds") or self.meta.get("seeds") or ()
        return tuple(int(s) for s in seeds)

    @property
    def resumed_without_buffers(self) -> bool:
        """The run was resumed from a checkpoint that held no replay buffers, so it is not an uninterrupted
        training: ``meta.json``'s ``inexact_resumes``, or, for records written before that field, fewer updates
        than the run's steps give (each such resume pauses learning until ``learning_starts`` new transitions)."""
        if "inexact_resumes" in self.meta:
            return bool(self.meta["inexact_resumes"])
        steps, updates = self.meta.get("steps"), self.meta.get("updates")
        every = self.config.get("update_every")
        starts = self.config.get("learning_starts") or int(self.get("learner.batch_size", 0)) * int(
            self.config.get("episode_length", 25)
        )
        if (
            steps is None
            or updates is None
            or not every
            or not starts
            or self.config.get("save_buffers")
            or int(self.config.get("updates_per_round", 1)) != 1
        ):
            return False
        every, starts = int(every), int(starts)
        # updates at steps every, 2 every, ... once at least `starts` transitions per run are stored
        expected = int(steps) // every - (starts - 1) // every
        return int(updates) < expected

    @property
    def code(self) -> Mapping[str, Any] | None:
        """``meta.json``'s ``environment.code`` (``{version, commit, dirty}`` of the last process that wrote the
        record), or None: a record written before the code revision was recorded."""
        code = (self.meta.get("environment") or {}).get("code")
        return code if isinstance(code, Mapping) else None

    @property
    def code_revisions(self) -> tuple[str | None, ...]:
        """The code revisions the run was trained under, in order: git commits (``version X`` for a package
        not run from a checkout): one, or more for a run resumed under other code (``meta.json``'s
        ``revisions``; a None entry: a part trained before revisions were recorded). ``()``: unrecorded."""
        revisions = [r for r in self.meta.get("revisions") or () if isinstance(r, Mapping)]
        if revisions:
            return (revisions[0].get("from"), *(r.get("to") for r in revisions))
        now = revision_id(self.code)
        return () if now is None else (now,)

    @property
    def finished_uninterrupted(self) -> bool:
        """Every planned episode recorded and never resumed without its buffers: the protocol's training,
        what claims, grids and pooled comparisons use."""
        return self.complete and not self.resumed_without_buffers

    def get(self, dotted_key: str, default: Any = None) -> Any:
        """Nested config lookup, e.g. ``record.get("learner.replay.recent")``."""
        node: Any = self.config
        for part in dotted_key.split("."):
            if not isinstance(node, Mapping) or part not in node:
                return default
            node = node[part]
        return node


def _plain(value: Any) -> Any:
    """Config value -> YAML-safe plain Python (dataclasses, numpy scalars/arrays, tuples, paths)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _plain(dataclasses.asdict(value))
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return value


def _atomic_write(path: Path, write: Any, mode: str) -> None:
    """Render with ``write(fh)`` into memory, then write atomically (:func:`macph.rundir.atomic_write_bytes`)."""
    buf = io.BytesIO() if "b" in mode else io.StringIO()
    write(buf)
    data = buf.getvalue()
    atomic_write_bytes(path, data if isinstance(data, bytes) else data.encode())


def _check_returns(returns: np.ndarray, runs: int, episodes: int, where: Path) -> np.ndarray:
    arr = np.asarray(returns)
    if arr.ndim != 2:
        raise ValueError(f"{where}: returns must be [runs, episodes_done], got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
        raise ValueError(f"{where}: returns must be real numbers, got dtype {arr.dtype}")
    if arr.shape[0] != runs:
        raise ValueError(f"{where}: returns has {arr.shape[0]} rows but config says runs={runs}")
    if arr.shape[1] > episodes:
        raise ValueError(f"{where}: returns has {arr.shape[1]} episodes but config says episodes={episodes}")
    return arr.astype(np.float32, copy=False)


def _check_config(config: Any, where: Path) -> dict[str, Any]:
    if not isinstance(config, Mapping):
        raise ValueError(f"{where}: config must be a mapping, got {type(config).__name__}")
    missing = [k for k in _REQUIRED if k not in config]
    if missing:
        raise ValueError(f"{where}: config lacks required key(s) {', '.join(missing)}")
    try:
        runs, episodes = int(config["runs"]), int(config["episodes"])
        cps = [int(c) for c in config.get("change_points") or ()]
        every = int(config.get("eval_every", DEFAULT_EVAL_EVERY))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: bad numeric config value ({exc})") from None
    if runs < 1 or episodes < 1 or every < 1:
        raise ValueError(f"{where}: runs, episodes and eval_every must be >= 1")
    if any(b <= a for a, b in zip([0, *cps], [*cps, episodes])):
        raise ValueError(f"{where}: change_points {cps} must increase strictly inside (0, {episodes})")
    seeds = config.get("seeds")
    if seeds is not None and len(seeds) != runs:
        raise ValueError(f"{where}: {len(seeds)} seeds for runs={runs}")
    return dict(config)


def _check_agent_returns(agent: np.ndarray, returns: np.ndarray, where: Path) -> np.ndarray:
    arr = np.asarray(agent)
    if arr.ndim != 3 or arr.shape[0] != returns.shape[0] or arr.shape[2] < 1:
        raise ValueError(
            f"{where}: agent returns must be [runs={returns.shape[0]}, episodes_done, agents], got shape {arr.shape}"
        )
    if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
        raise ValueError(f"{where}: agent returns must be real numbers, got dtype {arr.dtype}")
    if arr.shape[1] < returns.shape[1]:
        raise ValueError(f"{where}: {arr.shape[1]} episodes, fewer than the {returns.shape[1]} of {RETURNS_FILE}")
    return arr[:, : returns.shape[1]].astype(np.float32, copy=False)


def write_returns(
    run_dir: str | os.PathLike[str], returns: np.ndarray, agent_returns: np.ndarray | None = None
) -> Path:
    """Atomically (re)write ``returns.npy`` (the periodic update during training) and, when given,
    ``agent_returns.npy`` ``[runs, episodes_done, N]`` first.

    No validation against the config: use :func:`write_record` once first.
    """
    if agent_returns is not None:
        agent = np.ascontiguousarray(agent_returns, dtype=np.float32)
        _atomic_write(Path(run_dir) / AGENT_RETURNS_FILE, lambda fh: np.save(fh, agent, allow_pickle=False), "wb")
    path = Path(run_dir) / RETURNS_FILE
    arr = np.ascontiguousarray(returns, dtype=np.float32)
    _atomic_write(path, lambda fh: np.save(fh, arr, allow_pickle=False), "wb")
    return path


def write_record(
    run_dir: str | os.PathLike[str],
    config: Mapping[str, Any],
    returns: np.ndarray,
    meta: Mapping[str, Any] | None = None,
    agent_returns: np.ndarray | None = None,
) -> Path:
    """Write a run record: ``config.yaml``, ``returns.npy`` and (if given) ``meta.json`` and
    ``agent_returns.npy``.

    Each file is written atomically. The directory is created if needed.

    Args:
        run_dir: the run directory.
        config: the resolved config (see the module docstring for the keys); numpy scalars, tuples
            and paths are converted to plain YAML.
        returns: ``[runs, episodes_done]`` team returns (stored as float32).
        meta: optional JSON-serialisable mapping (``agent_names`` names the agents of ``agent_returns``).
        agent_returns: optional ``[runs, episodes_done, N]`` per-agent returns (stored as float32).

    Returns:
        The run directory.

    Raises:
        ValueError: if the config lacks a required key or does not match the returns' shape.
    """
    root = Path(run_dir)
    cfg = _check_config(_plain(config), root)
    arr = _check_returns(returns, int(cfg["runs"]), int(cfg["episodes"]), root)
    agent = None if agent_returns is None else _check_agent_returns(agent_returns, arr, root)
    root.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump(cfg, sort_keys=False)
    _atomic_write(root / CONFIG_FILE, lambda fh: fh.write(text), "w")
    write_returns(root, arr, agent)
    if meta is not None:
        blob = json.dumps(_plain(meta), indent=2, sort_keys=True)
        _atomic_write(root / META_FILE, lambda fh: fh.write(blob), "w")
    return root


def load_record(run_dir: str | os.PathLike[str]) -> RunRecord:
    """Read a run directory back (``agent_returns`` None when it holds no ``agent_returns.npy``).

    Raises:
        ValueError: naming the path, if the directory does not exist or holds no run (no
            ``config.yaml`` / ``returns.npy``), or a file is corrupt or inconsistent with the config
            (or ``agent_returns.npy`` with ``returns.npy`` or meta's ``agent_names``).
    """
    root = Path(run_dir)
    if not root.is_dir():
        raise ValueError(f"{root}: not a directory{'' if root.exists() else ' (it does not exist)'}")
    cfg_path, ret_path, meta_path = root / CONFIG_FILE, root / RETURNS_FILE, root / META_FILE
    if not cfg_path.is_file():
        raise ValueError(f"{root}: holds no run record ({CONFIG_FILE} missing)")
    try:
        raw = yaml.safe_load(cfg_path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ValueError(f"{cfg_path}: corrupt YAML ({exc})") from None
    cfg = _check_config(raw, cfg_path)
    if not ret_path.is_file():
        raise ValueError(f"{root}: holds no returns ({RETURNS_FILE} missing)")
    try:
        arr = np.load(ret_path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise ValueError(f"{ret_path}: corrupt or unreadable ({exc})") from None
    if not isinstance(arr, np.ndarray):
        raise ValueError(f"{ret_path}: not a single .npy array")
    arr = _check_returns(arr, int(cfg["runs"]), int(cfg["episodes"]), ret_path)
    arr.setflags(write=False)
    meta: Mapping[str, Any] = {}
    if meta_path.is_file():
        try:
            meta = json.loads(meta_path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"{meta_path}: corrupt JSON ({exc})") from None
        if not isinstance(meta, dict):
            raise ValueError(f"{meta_path}: must hold a JSON object")
    agent = _load_agent_returns(root / AGENT_RETURNS_FILE, arr)
    rec = RunRecord(
        path=root, config=MappingProxyType(cfg), returns=arr, meta=MappingProxyType(meta), agent_returns=agent
    )
    names = rec.agent_names
    if agent is not None and names is not None and len(names) != agent.shape[2]:
        raise ValueError(f"{root / AGENT_RETURNS_FILE}: {agent.shape[2]} agents, {META_FILE} names {len(names)}")
    return rec


def _load_agent_returns(path: Path, returns: np.ndarray) -> np.ndarray | None:
    if not path.is_file():
        return None
    try:
        agent = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise ValueError(f"{path}: corrupt or unreadable ({exc})") from None
    if not isinstance(agent, np.ndarray):
        raise ValueError(f"{path}: not a single .npy array")
    agent = np.ascontiguousarray(_check_agent_returns(agent, returns, path))
    agent.setflags(write=False)
    return agent


def load_finished(run_dir: str | os.PathLike[str]) -> RunRecord | None:
    """The record of a finished, uninterrupted run (one resumed without its replay buffers is not the
    protocol's training), else None (also for a directory that holds no readable record)."""
    try:
        rec = load_record(run_dir)
    except ValueError:
        return None
    return rec if rec.finished_uninterrupted else None


_RUN_KEYS = ("seed", "runs", "seeds", "run_indices", "save_buffers")
"""Config keys allowed to differ between records that :func:`merge_runs` pools: the seeds and the run
count, and whether checkpoints held buffers (which changes no result)."""


def _base_seed(rec: RunRecord) -> int:
    return int(rec.meta.get("base_seed", rec.config.get("seed", 0)))


def merge_runs(records: Sequence[RunRecord]) -> RunRecord:
    """Several finished records of one configuration trained with different base seeds, as one record.

    ``returns`` (and ``agent_returns`` where every record has them) are the records' rows one after
    another; ``runs`` is their total, ``merged_from`` lists the directories, and the result's path and
    meta are the first record's. Its statistics are those of independent runs only because the base
    seeds differ: every run's streams derive from ``(base_seed, run index)``
    (:data:`macph.training.run_dir.SEED_DERIVATION`), so two jobs with the same base seed would hold the
    same runs twice.

    Raises:
        ValueError: no records; a record unfinished or resumed without its buffers; records that trained
            different things (their :func:`~macph.training.config.training_identity` differs in anything but
            the seed and the run count, :data:`_RUN_KEYS`); two records with one base seed.
    """
    recs = list(records)
    if not recs:
        raise ValueError("merge_runs needs at least one record")
    if len(recs) == 1:
        return recs[0]
    for r in recs:
        if not r.finished_uninterrupted:
            why = "unfinished" if not r.complete else "resumed without its replay buffers"
            raise ValueError(f"{r.path}: {why}; only finished, uninterrupted runs are pooled")

    def identity(r: RunRecord) -> dict:
        # what the run trained (macph.training.config.training_identity: defaults filled in for records written
        # before a field existed, record-only fields dropped); the raw config where it does not load as one
        from macph.training.config import load_config, training_identity

        try:
            data = training_identity(load_config(Path(r.path) / CONFIG_FILE))
        except (OSError, ValueError):
            data = dict(r.config)
        return {k: v for k, v in data.items() if k not in _RUN_KEYS}

    first = identity(recs[0])
    for r in recs[1:]:
        other = identity(r)
        diff = sorted(k for k in set(first) | set(other) if first.get(k) != other.get(k))
        if diff:
            raise ValueError(
                f"{r.path} and {recs[0].path} differ in {', '.join(diff)}: not the same configuration, not pooled"
            )
    seeds = [_base_seed(r) for r in recs]
    if len(set(seeds)) != len(seeds):
        raise ValueError(
            f"records {', '.join(str(r.path) for r in recs)} share a base seed ({seeds}): their runs would be "
            "counted twice; train the extra runs with another --seed"
        )
    returns = np.concatenate([r.returns for r in recs], axis=0)
    returns.setflags(write=False)
    agents = [r.agent_returns for r in recs if r.agent_returns is not None]
    agent = np.concatenate(agents, axis=0) if len(agents) == len(recs) else None
    if agent is not None:
        agent.setflags(write=False)
    cfg = _deep_copy(recs[0].config)
    cfg["runs"] = int(returns.shape[0])
    cfg["merged_from"] = [str(r.path) for r in recs]
    cfg["merged_seeds"] = seeds
    cfg.pop("run_indices", None)
    cfg.pop("seeds", None)
    return RunRecord(recs[0].path, MappingProxyType(cfg), returns, recs[0].meta, agent)


def find_records(root: str | os.PathLike[str]) -> list[Path]:
    """All run directories (holding ``config.yaml`` and ``returns.npy``) at or below ``root``, sorted; old
    contents moved to a dated sibling (:func:`macph.outdir.is_moved_aside`) below ``root`` are left out."""
    from macph.outdir import is_moved_aside

    base = Path(root)
    found = (p.parent for p in base.rglob(CONFIG_FILE) if (p.parent / RETURNS_FILE).is_file())
    return sorted(d for d in found if not any(is_moved_aside(Path(n)) for n in d.relative_to(base).parts))


def split_per_run(record: RunRecord) -> list[RunRecord]:
    """A batched job's record as one record per configuration.

    A job may give some fields one value per run (:data:`macph.buffers.config.PER_RUN_FIELDS`: a list
    as long as ``runs``, e.g. Figure 5's σ_0 × σ_des points trained as the runs of one job). The
    record then splits into one :class:`RunRecord` per distinct combination of those values, in
    order of first appearance, each holding its runs' rows of ``returns`` and the scalar values in
    its config (``runs`` = its number of rows, ``run_indices`` = the rows it came from). A record
    without per-run values is returned as it is, alone.
    """
    keys = [k for k in PER_RUN_FIELDS if isinstance(record.get(k), (list, tuple))]
    if not keys:
        return [record]
    R = record.runs
    values = {k: list(record.get(k)) for k in keys}
    for k, v in values.items():
        if len(v) != R:
            raise ValueError(f"{record.path}: {k} gives {len(v)} per-run values for runs={R}")
    points: dict[tuple, list[int]] = {}
    for r in range(R):
        points.setdefault(tuple(values[k][r] for k in keys), []).append(r)
    parts = []
    for point, rows in points.items():
        cfg = _deep_copy(record.config)
        for k, v in zip(keys, point):
            node = cfg
            *head, last = k.split(".")
            for part in head:
                node = node[part]
            node[last] = v
        cfg["runs"] = len(rows)
        cfg["run_indices"] = rows
        if cfg.get("seeds"):
            cfg["seeds"] = [cfg["seeds"][r] for r in rows]
        arr = np.ascontiguousarray(record.returns[rows])
        arr.setflags(write=False)
        agent = None if record.agent_returns is None else np.ascontiguousarray(record.agent_returns[rows])
        if agent is not None:
            agent.setflags(write=False)
        parts.append(RunRecord(record.path, MappingProxyType(cfg), arr, record.meta, agent))
    return parts


def _deep_copy(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _deep_copy(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_deep_copy(v) for v in value]
    return value
