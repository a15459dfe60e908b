"""The lock and pyproject.toml agree: every declared dependency is pinned, inside its range, with hashes."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

from macph.provenance import LOCK_PATH, environment, lock_digest

ROOT = Path(__file__).resolve().parents[1]


def _declared() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return [Requirement(r) for r in project["dependencies"] + project["optional-dependencies"]["test"]]


def _locked() -> dict[str, tuple[Version, int, bool]]:
    """name -> (pinned version, number of hashes, whether the lock says it is a direct dependency)."""
    text = LOCK_PATH.read_text()
    out: dict[str, tuple[Version, int, bool]] = {}
    for block in re.split(r"\n(?=[A-Za-z0-9])", text):
        m = re.match(r"([A-Za-z0-9._-]+)==(\S+)", block)
        if m:
            out[canonicalize_name(m[1])] = (
                Version(m[2]),
                block.count("--hash=sha256:"),
                "macph (pyproject.toml)" in block,
            )
    return out


def test_every_declared_dependency_is_locked_inside_its_range() -> None:
    locked = _locked()
    for req in _declared():
        name = canonicalize_name(req.name)
        assert name in locked, f"{req} is declared in pyproject.toml but missing from the lock: run make lock"
        version, hashes, _ = locked[name]
        assert req.specifier.contains(version, prereleases=True), (
            f"lock pins {name}=={version} outside {req}: run make lock"
        )
        assert hashes >= 1, f"{name} has no hash in the lock"


def test_the_lock_has_no_direct_dependency_that_pyproject_dropped() -> None:
    declared = {canonicalize_name(r.name) for r in _declared()}
    stale = sorted(n for n, (_, _, direct) in _locked().items() if direct and n not in declared)
    assert not stale, f"the lock pins {stale} for pyproject.toml, which no longer asks for them: run make lock"


def test_every_locked_package_has_a_hash() -> None:
    assert all(h >= 1 for _, h, _ in _locked().values())


@pytest.mark.parametrize("req", _declared(), ids=str)
def test_declared_ranges_have_an_upper_bound(req: Requirement) -> None:
    assert any(s.operator in ("<", "<=", "==", "~=") for s in req.specifier), f"{req} has no upper bound"


def test_environment_record_names_the_lock_and_packages() -> None:
    env = environment()
    assert env["lock_sha256"] == lock_digest() and len(env["lock_sha256"]) == 64
    names = {p.split("==")[0].lower() for p in env["packages"]}
    assert {"torch", "numpy", "macph"} <= names
