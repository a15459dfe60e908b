from dataclasses import dataclass, field
from typing import Literal

import pytest

from macph.configs import ConfigError, field_docs, from_dict, parse_value, set_dotted, to_dict


@dataclass(frozen=True)
class Inner:
    x: float = 1.0
    """An inner number."""
    kind: Literal["a", "b"] = "a"
    """A choice."""

    def __post_init__(self):
        if self.x <= 0:
            raise ValueError(f"inner.x must be > 0, got {self.x}")


@dataclass(frozen=True)
class Outer:
    n: int = 3
    """A count."""
    flag: bool = False
    """A switch."""
    points: tuple[int, ...] | None = None
    """Optional points."""
    inner: Inner = field(default_factory=Inner)
    """Nested group."""


def test_round_trip():
    cfg = Outer(n=5, points=(1, 2), inner=Inner(x=2.5, kind="b"))
    assert from_dict(Outer, to_dict(cfg)) == cfg


@pytest.mark.parametrize(
    "data, message",
    [
        ({"nn": 1}, "unknown config key nn"),
        ({"inner": {"y": 1}}, "unknown config key inner.y"),
        ({"n": "three"}, "n must be an integer, got 'three'"),
        ({"n": 2.5}, "n must be an integer"),
        ({"flag": 1}, "flag must be true or false"),
        ({"inner": {"kind": "c"}}, "inner.kind must be one of"),
        ({"inner": {"x": -1.0}}, "inner.x must be > 0, got -1.0"),
        ({"points": 3}, "points must be a list"),
        ({"inner": 5}, "inner must be a mapping"),
    ],
)
def test_errors_name_the_field(data, message):
    with pytest.raises(ConfigError, match=message.replace(".", r"\.").replace("(", r"\(")):
        from_dict(Outer, data)


def test_int_accepted_for_float_and_whole_float_for_int():
    cfg = from_dict(Outer, {"n": 4.0, "inner": {"x": 2}})
    assert cfg.n == 4 and isinstance(cfg.n, int) and cfg.inner.x == 2.0 and isinstance(cfg.inner.x, float)


def test_parse_value_and_set_dotted():
    assert parse_value("1e-3") == 1e-3
    assert parse_value("true") is True
    assert parse_value("[1, 2]") == [1, 2]
    assert parse_value("mse") == "mse"
    d = {}
    set_dotted(d, "inner.x", 3.0)
    assert d == {"inner": {"x": 3.0}}


def test_field_docs_flattens_and_reads_docstrings():
    rows = {name: (default, doc) for name, default, doc in field_docs(Outer)}
    assert rows["n"] == ("3", "A count.")
    assert rows["inner.kind"] == ("'a'", "A choice.")
