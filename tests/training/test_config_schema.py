"""The config space, tested from its schema: every field ``macph fields`` lists gets wrong types, non-finite,
out-of-range and huge values, through ``--set`` and through a YAML file.

Each one is refused with one ``error:`` line naming the field (exit status 2, nothing left behind) or accepted,
with the value recorded as given (no silent coercion), and trains. The two routes must agree exactly. Fields
come from :func:`macph.configs.config_schema`, so a field added to the config (a learner switch, a Phase field
inside ``phases``) is covered the day it is added. The default suite draws one value per field and kind of
value with a fixed seed and trains a bounded sample of the accepted ones; ``-m slow`` runs every value both
ways and trains every accepted one. The hand-written battery (tests/cli/test_battery.py) stays for the
cases a schema cannot generate.
"""

from __future__ import annotations

import dataclasses
import random
import signal
import time
import types
from pathlib import Path
from typing import Any, Literal, Union, get_args, get_origin

import pytest
import yaml
from typer.testing import CliRunner

from macph.cli import app
from macph.configs import ConfigError, config_schema, load_yaml, parse_value, set_dotted
from macph.training import resolve_train_config
from macph.training.config import TrainConfig

BASE: dict[str, Any] = {
    "scenario": "navigation-ns",
    "runs": 1,
    "episodes": 4,
    "change_points": [1, 2],
    "learning_starts": 32,
    "update_every": 10,
    "eval_every": 2,
    "checkpoint_every": 2,
    "tensorboard": False,
    "learner": {"batch_size": 16, "hidden": 8, "replay": {"capacity": 200, "recent": 4}},
}
"""A -ns scenario (so phases and change points apply), small enough that an accepted case trains in a second."""
SCHEMA = config_schema(TrainConfig)
TRAIN_SECONDS = 3.0
"""An accepted case that still trains after this long counts as training (huge episodes, huge episode_length)."""

# --------------------------------------------------------------------------------------- the generator


def _kinds(tp: Any) -> set[str]:
    """The kinds of value an annotation takes: int, float, bool, str, list, dict, none, any."""
    origin = get_origin(tp)
    if tp is Any:
        return {"any"}
    if tp is type(None):
        return {"none"}
    if origin is Literal:
        return {"str"}
    if origin in (Union, types.UnionType):
        return set().union(*(_kinds(a) for a in get_args(tp)))
    if origin in (tuple, list):
        return {"list"}
    if tp is dict or origin is dict:
        return {"dict"}
    return {{bool: "bool", int: "int", float: "float", str: "str"}.get(tp, "any")}


HUGE_INT = "1" + "0" * 40
VALUES: dict[str, dict[str, list[str]]] = {
    # kind of the field -> kind of value -> YAML texts
    "number": {
        "wrong type": ["'7'", "'2000'", "abc", "[1]", "true", "{a: 1}", "2024-01-01"],
        "non-finite": [".inf", "-.inf", ".nan", "1e400"],
        "out of range": ["-1", "0", "-9223372036854775808", "2", "-0.5", "0.5"],
        "huge": ["1000000000000", "9223372036854775807", "9223372036854775808", "1e30", "1e308", HUGE_INT],
    },
    "bool": {
        "wrong type": ["1", "0", "'true'", "[true]", "2.5", "abc", "{a: 1}"],
        "non-finite": [".inf", ".nan"],
        "out of range": ["-1"],
        "huge": [HUGE_INT],
    },
    "str": {
        "wrong type": ["3", "[x]", "true", "{a: 1}", "2.5"],
        "non-finite": [".inf", ".nan"],
        "out of range": ["bogus", "''", "'  '"],
        "huge": ["x" * 5000, HUGE_INT],
    },
    "list": {
        "wrong type": ["3", "abc", "{a: 1}", "[abc]", "[[1]]", "true"],
        "non-finite": ["[.inf]", "[.nan]", ".inf"],
        "out of range": ["[]", "[-1]", "[0]", "[2, 1]"],
        "huge": ["[1000000000000]", f"[{HUGE_INT}]", "[1e308]"],
    },
    "dict": {
        "wrong type": ["3", "[1]", "abc", "true"],
        "non-finite": ["{a: .inf}", ".inf"],
        "out of range": ["{}"],
        "huge": ["{a: " + HUGE_INT + "}"],
    },
}
CATEGORIES = ("wrong type", "non-finite", "out of range", "huge")


def _table(kinds: set[str]) -> dict[str, list[str]]:
    """The YAML texts for a field of these kinds (a union draws from each of its kinds)."""
    keys = (["number"] if kinds & {"int", "float"} else []) + [k for k in ("bool", "str", "list", "dict") if k in kinds]
    if not keys:
        keys = ["str"]
    return {c: [v for k in keys for v in VALUES[k][c]] for c in CATEGORIES}


@dataclasses.dataclass(frozen=True)
class Case:
    field: str
    """The schema's dotted name (``phases[].damping`` for a field of every phase mapping)."""
    category: str
    text: str
    """The value as it is typed: YAML."""

    @property
    def leaf(self) -> str:
        return self.field.rsplit(".", 1)[-1].removesuffix("[]")

    def overrides(self) -> dict[str, Any]:
        """``--set`` keys and values: a Phase field goes in the second of three phase mappings."""
        if "[]." in self.field:
            group, name = self.field.split("[].")
            return {group: f"[{{}}, {{{name}: {self.text}}}, {{}}]"}
        return {self.field: self.text}

    def id(self) -> str:
        text = self.text if len(self.text) < 24 else self.text[:20] + "..."
        return f"{self.field}={text}"


def all_cases() -> list[Case]:
    out = []
    for f in SCHEMA:
        for category, texts in _table(_kinds(f.type)).items():
            out += [Case(f.name, category, t) for t in texts]
    return out


def sampled_cases(seed: int = 0) -> list[Case]:
    """One value per field and kind of value, drawn with a fixed seed."""
    rng = random.Random(seed)
    out = []
    for f in SCHEMA:
        for category, texts in _table(_kinds(f.type)).items():
            out.append(Case(f.name, category, rng.choice(texts)))
    return out


# --------------------------------------------------------------------------------------- the checks


def _write_yaml(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _resolve(case: Case, route: str, tmp: Path) -> TrainConfig | str:
    """The config, or the refusal's message, of a case through one route (the config layer only)."""
    try:
        if route == "set":
            base = _write_yaml(tmp / "base.yaml", BASE)
            over = {k: parse_value(v) for k, v in case.overrides().items()}
            return resolve_train_config(config_file=base, overrides=over)
        return resolve_train_config(config_file=_case_yaml(case, tmp))
    except ConfigError as exc:
        return f"error: {exc}"


def _case_yaml(case: Case, tmp: Path) -> Path:
    """A YAML file of BASE with the case's value typed in under its (nested) key, exactly as given."""
    data = yaml.safe_load(yaml.safe_dump(BASE))
    marks = {}
    for i, (key, text) in enumerate(case.overrides().items()):
        set_dotted(data, key, f"__VALUE{i}__")
        marks[f"__VALUE{i}__"] = text
    text = yaml.safe_dump(data, sort_keys=False, width=10**6)
    for mark, value in marks.items():
        text = text.replace(mark, value)
    path = tmp / "case.yaml"
    path.write_text(text)
    return path


SETS = {"phases[].disabled_agents"}
"""Fields that hold a set (recorded sorted: the order given means nothing)."""


def _lookup(cfg: dict, case: Case) -> Any:
    if "[]." in case.field:
        group, name = case.field.split("[].")
        value = cfg[group][1][name]
        return sorted(value) if case.field in SETS else value
    node: Any = cfg
    for part in case.field.split("."):
        node = node[part]
    return node


def _same_value(recorded: Any, given: Any) -> bool:
    """Recorded as given, allowing the exact conversions (int <-> whole float, list <-> tuple)."""
    if isinstance(given, bool) or isinstance(recorded, bool):
        return type(given) is type(recorded) and given == recorded
    if isinstance(given, str) or isinstance(recorded, str):
        return type(given) is type(recorded) and given == recorded
    if isinstance(given, (int, float)) and isinstance(recorded, (int, float)):
        if isinstance(recorded, float) and isinstance(given, int):  # a float field given an integer: its float
            return recorded == float(given)
        return recorded == given
    if isinstance(given, (list, tuple)) and isinstance(recorded, (list, tuple)):
        return len(given) == len(recorded) and all(_same_value(r, g) for r, g in zip(recorded, given))
    if isinstance(given, dict) and isinstance(recorded, dict):
        return all(k in recorded and _same_value(recorded[k], v) for k, v in given.items())
    return recorded == given


def _given(case: Case) -> Any:
    value = load_yaml(case.text)
    return sorted(value) if case.field in SETS and isinstance(value, list) else value


class _Budget(BaseException):
    """The accepted case trained for TRAIN_SECONDS: it trains."""


def _alarm(signum: int, frame: Any) -> None:
    raise _Budget


def _budget_inside(exc: BaseException | None) -> bool:
    """Whether the budget's alarm is in ``exc``'s chain (a lazy import it interrupted can raise its own error,
    e.g. matplotlib's docstring table a KeyError, on a loaded machine)."""
    seen = 0
    while exc is not None and seen < 20:
        if isinstance(exc, _Budget):
            return True
        exc, seen = exc.__cause__ or exc.__context__, seen + 1
    return False


def _snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else b"<dir>") for p in root.rglob("*")}


def _cli(case: Case, route: str, tmp: Path, train: bool) -> None:
    """Run the case through the CLI: refused in one line naming the field with nothing left behind, or accepted,
    recorded as given, and training (checked only when ``train``)."""
    tmp.mkdir(parents=True, exist_ok=True)
    out = tmp / "run"
    if route == "set":
        args = ["--config", str(_write_yaml(tmp / "base.yaml", BASE))]
        args += [f"--set={k}={v}" for k, v in case.overrides().items()]
    else:
        args = ["--config", str(_case_yaml(case, tmp))]
    before = _snapshot(tmp)
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, TRAIN_SECONDS)
    started = time.time()
    try:
        result = CliRunner().invoke(app, ["train", "--no-progress", "--out", str(out), *args])
    except _Budget:
        result = None
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    if result is not None and _budget_inside(result.exception):
        result = None  # the alarm landed inside a library that turned it into its own error: it was training
    if result is not None and result.exit_code == 2:
        lines = [line for line in result.output.splitlines() if line.strip()]
        assert len(lines) == 1 and lines[0].startswith("error:"), (case, route, result.output)
        assert case.leaf in lines[0], (case, route, lines[0])
        assert not out.exists() and _snapshot(tmp) == before, (case, route, "left files behind")
        return
    if result is not None:
        assert result.exception is None or isinstance(result.exception, SystemExit), (case, route, result.output)
        assert "Traceback" not in result.output, (case, route, result.output)
        assert result.exit_code in (0, 3), (case, route, result.exit_code, result.output)  # 3: every run diverged
    assert (out / "config.yaml").exists() or time.time() - started >= TRAIN_SECONDS, (case, route)
    if (out / "config.yaml").exists():
        recorded = yaml.safe_load((out / "config.yaml").read_text())
        assert _same_value(_lookup(recorded, case), _given(case)), (case, route, _lookup(recorded, case))


def _check(case: Case, tmp: Path, both_routes: bool, train: bool) -> str:
    """Both routes agree at the config layer; the CLI says one line or trains. Returns accepted / refused."""
    tmp.mkdir(parents=True, exist_ok=True)
    by_set, by_yaml = _resolve(case, "set", tmp), _resolve(case, "yaml", tmp)
    assert by_set == by_yaml, (case, by_set, by_yaml)
    if isinstance(by_set, str):
        assert "\n" not in by_set and case.leaf in by_set, (case, by_set)
    if train or isinstance(by_set, str):
        routes = ("set", "yaml") if both_routes else (("set", "yaml")[hash(case.field) % 2],)
        for route in routes:
            _cli(case, route, tmp / route, train)
    return "refused" if isinstance(by_set, str) else "accepted"


# --------------------------------------------------------------------------------------- the tests


@pytest.fixture(scope="module", autouse=True)
def _imports_done(tmp_path_factory):
    """One full training through the CLI before any case runs under the time budget: every module a training
    imports lazily (torch's, matplotlib's, TensorBoard's) is then imported, so the budget's alarm never lands in
    the middle of an import (which leaves a half-imported module behind for every later case)."""
    tmp = tmp_path_factory.mktemp("warm")
    base = _write_yaml(tmp / "base.yaml", {**BASE, "tensorboard": True})
    result = CliRunner().invoke(app, ["train", "--no-progress", "--out", str(tmp / "run"), "--config", str(base)])
    assert result.exit_code == 0, result.output


def test_the_schema_covers_every_field_macph_fields_lists():
    from macph.configs import field_docs

    names = {f.name for f in SCHEMA}
    assert names == {name for name, _, _ in field_docs(TrainConfig)}
    assert {"learner.replay.capacity", "learner.lr", "threads", "phases[].damping", "phases[].n_obstacles"} <= names
    assert len(sampled_cases()) >= 4 * len(SCHEMA)


def test_the_issue_cases_are_refused_up_front(tmp_path):
    for case in (
        Case("learner.replay.capacity", "wrong type", "'2000'"),
        Case("learner.lr", "non-finite", ".inf"),
        Case("learner.lr", "non-finite", "1e400"),
        Case("eval_every", "wrong type", "true"),
        Case("threads", "huge", "100000"),
        Case("learner.update_threads", "huge", "100000"),
    ):
        for route in ("set", "yaml"):
            where = tmp_path / f"{case.leaf}-{route}-{len(case.text)}"
            _cli(case, route, where, train=False)
            assert not (where / "run").exists(), case


TRAINED_IN_DEFAULT = 12
"""Accepted cases the default suite trains (drawn with the seed); the rest are checked at the config layer."""


def test_every_field_and_kind_of_value_through_set_and_yaml(tmp_path):
    """Bounded: one value per field and kind; a fixed sample of the accepted ones trains (well under a minute)."""
    cases = sampled_cases(seed=0)
    rng = random.Random(1)
    train = set(rng.sample(range(len(cases)), k=min(len(cases), 4 * TRAINED_IN_DEFAULT)))
    outcomes: dict[str, int] = {}
    trained = 0
    started = time.time()
    for i, case in enumerate(cases):
        do_train = i in train and trained < TRAINED_IN_DEFAULT
        outcome = _check(case, tmp_path / str(i), both_routes=False, train=do_train)
        trained += do_train and outcome == "accepted"
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
    assert outcomes.get("refused", 0) > len(cases) // 2, outcomes  # most of these values are wrong
    assert time.time() - started < 120, "the default setting must stay bounded"


@pytest.mark.slow
@pytest.mark.parametrize("field", [f.name for f in SCHEMA])
def test_every_value_both_ways_and_every_accepted_one_trains(tmp_path, field):
    for i, case in enumerate(c for c in all_cases() if c.field == field):
        _check(case, tmp_path / str(i), both_routes=True, train=True)
