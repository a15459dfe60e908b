"""Typed, frozen configuration: conversion between nested dataclasses and plain data.

Every config in the project is a frozen dataclass with a docstring under each field. A run's
resolved config is saved as plain data (YAML) next to its results; this module turns such data
back into the dataclass, checking every key and every type on the way, so a typo or a wrong type
is a clear :class:`ConfigError` naming the dotted field, never a silent default.

Values are read as YAML (:func:`load_yaml`, for ``--set`` values and config files alike) with numbers
as in YAML 1.2 and Python: ``1e-3`` is a number, ``010`` is ten, ``1:30`` is a string, and a quoted
``'2000'`` stays a string (refused where a number is expected). Every float must be finite and within
float32's range, and every integer fit in 64 bits.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import math
import re
import types
from typing import Any, Literal, NamedTuple, Union, get_args, get_origin, get_type_hints

import yaml


class ConfigError(ValueError):
    """A configuration value or key is invalid; the message names the field."""


INT64 = 2**63
"""Every config integer lies in ``(-INT64, INT64)``: what numpy and torch hold (seeds, sizes, counters)."""
FLOAT32_MAX = 3.4028234663852886e38
"""Every config float is at most this in magnitude: the networks, losses and noise are float32 tensors."""


def _show(value: Any, limit: int = 60) -> str:
    """``repr(value)``, shortened for a one-line message (a 400-digit integer, a long list)."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit - 12]}...({len(text)} chars)"


# ---------------------------------------------------------------------------------------- YAML values
class DuplicateKeyError(yaml.constructor.ConstructorError):
    """A mapping names one key twice (YAML would silently keep the last)."""


_INT = re.compile(r"^(?:[-+]?[0-9][0-9_]*|[-+]?0x[0-9a-fA-F_]+|[-+]?0o[0-7_]+|[-+]?0b[01_]+)$")
_FLOAT = re.compile(
    r"^(?:[-+]?(?:[0-9][0-9_]*\.[0-9_]*|\.[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)?|[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+"
    r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"
)
_NUMBER_START = list("-+0123456789.")


def _numbers_resolvers(keep_yaml11: bool = False) -> dict:
    """SafeLoader's implicit resolvers with YAML 1.2's numbers instead of YAML 1.1's (no sexagesimal ``1:30``,
    no octal ``010``, exponents without a dot); ``keep_yaml11``: beside them (a dumper that quotes what
    either reading would take for a number)."""
    numbers = () if keep_yaml11 else ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float")
    table = {
        k: [(tag, rx) for tag, rx in v if tag not in numbers]
        for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }
    for first in _NUMBER_START:
        table.setdefault(first, [])
        table[first] = [("tag:yaml.org,2002:int", _INT), ("tag:yaml.org,2002:float", _FLOAT), *table[first]]
    return table


class Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` with YAML 1.2 numbers (module docstring) that refuses a key given twice."""

    def construct_mapping(self, node, deep=False):  # noqa: ANN001, ANN201 - yaml's signature
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise DuplicateKeyError(None, None, f"key {key!r} appears twice", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node):  # noqa: ANN001, ANN201 - yaml's signature
        text = str(self.construct_scalar(node)).replace("_", "")
        digits = text.lstrip("+-")
        return int(text, 0) if digits[:2].lower() in ("0x", "0o", "0b") else int(text, 10)


Loader.yaml_implicit_resolvers = _numbers_resolvers()
Loader.add_constructor("tag:yaml.org,2002:int", Loader.construct_yaml_int)


class Dumper(yaml.SafeDumper):
    """``yaml.SafeDumper`` that quotes every string :class:`Loader` or ``yaml.safe_load`` would read as
    something else (``'1e5'``, ``'1:30'``)."""


Dumper.yaml_implicit_resolvers = _numbers_resolvers(keep_yaml11=True)


def load_yaml(text: str) -> Any:
    """Parse YAML text with :class:`Loader` (raises ``yaml.YAMLError``)."""
    return yaml.load(text, Loader=Loader)  # noqa: S506 - a safe loader


def dump_yaml(data: Any) -> str:
    """YAML text of plain data that :func:`load_yaml` reads back as the same data."""
    return yaml.dump(data, Dumper=Dumper, sort_keys=False)


def to_dict(cfg: Any) -> Any:
    """Plain-data view of a (nested) dataclass: dicts, lists, scalars."""
    if dataclasses.is_dataclass(cfg) and not isinstance(cfg, type):
        return {f.name: to_dict(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}
    if isinstance(cfg, (list, tuple)):
        return [to_dict(v) for v in cfg]
    if isinstance(cfg, dict):
        return {k: to_dict(v) for k, v in cfg.items()}
    return cfg


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _coerce(value: Any, tp: Any, path: str) -> Any:
    """Check (and minimally convert) ``value`` against the annotation ``tp``."""
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin is Literal:
        choices = get_args(tp)
        if value not in choices:
            raise ConfigError(f"{path} must be one of {list(choices)}, got {value!r}")
        return value
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, path)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if len(errors) == 1 else f"{path}: invalid value {value!r}")
    if origin in (tuple, list):
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path} must be a list, got {value!r}")
        args = get_args(tp)
        if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
            items = [_coerce(v, args[0], f"{path}[{i}]") for i, v in enumerate(value)]
        elif origin is tuple and args:
            if len(args) != len(value):
                raise ConfigError(f"{path} must have {len(args)} items, got {len(value)}")
            items = [_coerce(v, a, f"{path}[{i}]") for i, (v, a) in enumerate(zip(value, args))]
        else:
            elem = args[0] if args else Any
            items = [_coerce(v, elem, f"{path}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if tp is dict or origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{path} must be a mapping, got {value!r}")
        key_tp, val_tp = get_args(tp) or (Any, Any)
        out = {}
        for k, v in value.items():
            out[_coerce(k, key_tp, f"{path} key")] = _coerce(v, val_tp, f"{path}.{k}")
        return out
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, dict):
            raise ConfigError(f"{path} must be a mapping of {tp.__name__} fields, got {value!r}")
        return from_dict(tp, value, path)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path} must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if not (isinstance(value, float) and value.is_integer()):
                raise ConfigError(f"{path} must be an integer, got {_show(value)}")
            value = int(value)  # 1e6: a whole number written as a float
        if not -INT64 < value < INT64:
            raise ConfigError(f"{path} must be an integer of 64 bits (|value| < 2**63), got {_show(value)}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path} must be a number, got {_show(value)}")
        try:
            number = float(value)
        except OverflowError:  # an integer beyond any float
            number = math.inf
        if not math.isfinite(number):
            raise ConfigError(f"{path} must be a finite number, got {_show(value)}")
        if abs(number) > FLOAT32_MAX:
            raise ConfigError(
                f"{path} must be a number of float32 range (|value| <= 3.4e38: tensors are float32), got {_show(value)}"
            )
        return number
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path} must be a string, got {_show(value)}")
        return value
    if inspect.isclass(tp) and not isinstance(value, tp):
        raise ConfigError(f"{path} must be of type {_type_name(tp)}, got {value!r}")
    return value


def check_value(value: Any, tp: Any, path: str) -> Any:
    """``value`` checked against the annotation ``tp`` (minimally converted: a whole float to int, an int to
    float, a list to a tuple); raises :class:`ConfigError` naming ``path``."""
    return _coerce(value, tp, path)


def from_dict(cls: type, data: dict, path: str = "") -> Any:
    """Build the dataclass ``cls`` from plain data; unknown keys and wrong types are errors.

    Missing keys take the field's default. ``__post_init__`` validation errors (ValueError) are
    re-raised as :class:`ConfigError` with the same message.
    """
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = f"{path}." if path else ""
        raise ConfigError(f"unknown config key {where}{unknown[0]!s}; valid keys here: {', '.join(sorted(fields))}")
    kwargs = {}
    for name, value in data.items():
        kwargs[name] = _coerce(value, hints[name], f"{path}.{name}" if path else name)
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        raise ConfigError(str(exc)) from exc


def parse_value(text: str) -> Any:
    """Parse a ``--set KEY=VALUE`` value as YAML, as a config file's value is read (:func:`load_yaml`):
    ``1e-3``, ``.inf``, ``true``, ``[1, 2]``, ``{damping: 0.5}``; a quoted ``'2000'`` is the string. Text that
    is no valid YAML stays the string it is (refused where it does not fit)."""
    try:
        return load_yaml(text)
    except yaml.YAMLError:
        return text


def set_dotted(data: dict, key: str, value: Any) -> None:
    """``data['a']['b'] = value`` for ``key = 'a.b'`` (creating inner dicts as needed)."""
    parts = key.split(".")
    node = data
    for part in parts[:-1]:
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        elif not isinstance(child, dict):
            raise ConfigError(f"config key {key}: {part} is not a group of fields")
        node = child
    node[parts[-1]] = value


def merge(base: dict, override: dict) -> dict:
    """Recursive dict merge: ``override`` wins, nested dicts merge."""
    out = dict(base)
    for k, v in override.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = v
    return out


ITEMS = "items"
"""Field metadata key: the dataclass whose fields each mapping of a list-of-mappings field holds (``phases``:
:class:`~macph.envs.schedule.Phase`), so the schema lists them too, as ``phases[].damping``."""


class SchemaField(NamedTuple):
    """One leaf of a config schema: its dotted name, annotation, default and docstring."""

    name: str
    type: Any
    default: Any
    doc: str


def config_schema(cls: type, prefix: str = "") -> list[SchemaField]:
    """Every leaf field of the dataclass ``cls``, nested dataclasses flattened (``learner.replay.capacity``), and
    the fields of the mappings a list field holds (:data:`ITEMS` metadata) as ``name[].field``. What
    ``macph fields`` lists, and what the configuration property tests draw from."""
    docs = _attribute_docstrings(cls)
    hints = get_type_hints(cls)
    rows: list[SchemaField] = []
    for f in dataclasses.fields(cls):
        name, tp = f"{prefix}{f.name}", hints[f.name]
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            rows.extend(config_schema(tp, prefix=f"{name}."))
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = dataclasses.MISSING
        rows.append(SchemaField(name, tp, default, docs.get(f.name, "")))
        items = f.metadata.get(ITEMS)
        if items is not None:
            rows.extend(config_schema(items, prefix=f"{name}[]."))
    return rows


def field_docs(cls: type, prefix: str = "") -> list[tuple[str, str, str]]:
    """``(dotted name, default, docstring)`` for every field of :func:`config_schema`.

    Field docstrings are the string literal right under each field in the class source.
    """
    return [
        (f.name, "(required)" if f.default is dataclasses.MISSING else repr(to_dict(f.default)), f.doc)
        for f in config_schema(cls, prefix)
    ]


def _attribute_docstrings(cls: type) -> dict[str, str]:
    try:
        source = inspect.getsource(cls)
    except (OSError, TypeError):
        return {}
    import textwrap

    tree = ast.parse(textwrap.dedent(source))
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    docs: dict[str, str] = {}
    for prev, node in zip(body, body[1:]):
        if (
            isinstance(prev, ast.AnnAssign)
            and isinstance(prev.target, ast.Name)
            and isinstance(node, ast.Expr)
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, str)
        ):
            docs[prev.target.id] = " ".join(node.value.value.split())
    return docs


__all__ = [
    "ConfigError",
    "Dumper",
    "check_value",
    "DuplicateKeyError",
    "FLOAT32_MAX",
    "INT64",
    "ITEMS",
    "Loader",
    "SchemaField",
    "config_schema",
    "dump_yaml",
    "load_yaml",
    "to_dict",
    "from_dict",
    "parse_value",
    "set_dotted",
    "merge",
    "field_docs",
]
