"""Change-point schedules: phases per episode, random change points, validation, plain data."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from macph.envs import Phase, Schedule, paper_schedule


@pytest.mark.parametrize(
    "scenario, cps",
    [("navigation-ns", (40_000, 60_000)), ("communication-ns", (20_000, 30_000))],
)
def test_paper_schedules(scenario: str, cps: tuple[int, int]) -> None:
    s = paper_schedule(scenario)
    a, b = cps
    expect = {0: 0, a - 1: 0, a: 1, b - 1: 1, b: 2, 10 * b: 2}
    assert {e: s.phase_at(e) for e in expect} == expect
    assert s.phase(a - 1).n_obstacles == 0
    ph = s.phase(a)
    assert (ph.n_obstacles, ph.radius, ph.visible, ph.contact_penalty) == (2, 0.2, False, 1.0)
    assert s.phase(b).n_obstacles == 0
    assert s.first_episode(1) == a and s.first_episode(2) == b and s.first_episode(0) == 0
    assert s.max_obstacles == 2 and not s.any_visible


def test_obstacle_positions_inside_area_not_overlapping_and_reproducible() -> None:
    for seed in range(20):
        s = Schedule((5,), (Phase(0), Phase(4, radius=0.2)), seed=seed)
        p = s.obstacle_positions(1)
        assert p.shape == (4, 2) and np.all(np.abs(p) <= 0.9)
        d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(4) * 9
        assert d.min() >= 0.4
        np.testing.assert_array_equal(p, Schedule((5,), (Phase(0), Phase(4)), seed=seed).obstacle_positions(1))
    a = paper_schedule("navigation-ns", seed=1).obstacle_positions(1)
    b = paper_schedule("navigation-ns", seed=2).obstacle_positions(1)
    assert not np.allclose(a, b)
    fixed = Schedule.stationary(Phase(1, positions=((0.5, -0.5),)))
    np.testing.assert_array_equal(fixed.obstacle_positions(0), [[0.5, -0.5]])


def test_random_change_points_reproducible_from_seed() -> None:
    a = Schedule.random(0.002, 20_000, seed=3)
    b = Schedule.random(0.002, 20_000, seed=3)
    c = Schedule.random(0.002, 20_000, seed=4)
    assert a == b and a.change_points == b.change_points
    assert a.change_points != c.change_points
    assert 10 < len(a.change_points) < 80  # about 0.002 * 20000 = 40
    assert all(0 < x < 20_000 for x in a.change_points)
    assert [p.n_obstacles for p in a.phases[:4]] == [0, 2, 0, 2]
    assert Schedule.random(0.0, 100, seed=0).change_points == ()
    assert Schedule.random(1.0, 5, seed=0).change_points == (1, 2, 3, 4)


@pytest.mark.parametrize(
    "make, field, value",
    [
        (lambda: Schedule((40, 20), (Phase(),) * 3), "change_points", "(40, 20)"),
        (lambda: Schedule((0, 20), (Phase(),) * 3), "change_points", "(0, 20)"),
        (lambda: Schedule((5, 5), (Phase(),) * 3), "change_points", "(5, 5)"),
        (lambda: Schedule((5,), (Phase(),)), "phases", "1 phases"),
        (lambda: Schedule((), (Phase(),), seed=-1), "seed", "-1"),
        (lambda: Phase(n_obstacles=-1), "n_obstacles", "-1"),
        (lambda: Phase(radius=0.0), "radius", "0.0"),
        (lambda: Phase(radius=-0.2), "radius", "-0.2"),
        (lambda: Phase(contact_penalty=-1.0), "contact_penalty", "-1.0"),
        (lambda: Phase(2, positions=((0.0, 0.0),)), "positions", "((0.0, 0.0),)"),
        (lambda: Schedule.random(1.5, 10, 0), "hazard", "1.5"),
        (lambda: paper_schedule("navigation-ns").scaled(0.0), "f", "0.0"),
        (lambda: paper_schedule("nope"), "scenario", "nope"),
    ],
)
def test_validation_errors_name_field_and_value(make, field: str, value: str) -> None:  # noqa: ANN001
    with pytest.raises(ValueError) as ei:
        make()
    msg = str(ei.value)
    assert field in msg and value in msg, msg


def test_plain_data_roundtrip_and_scaled() -> None:
    s = Schedule((3, 9), (Phase(0), Phase(2, positions=((0.1, 0.2), (-0.5, 0.5)), visible=True), Phase(1)), seed=5)
    d = s.to_dict()
    assert Schedule.from_dict(json.loads(json.dumps(d))) == s
    p = paper_schedule("navigation-ns")
    assert p.scaled(0.001).change_points == (40, 60)
    assert p.scaled(1e-6).change_points == (1, 2)  # rounded, >= 1, kept strictly increasing
    assert p.scaled(0.001).phases == p.phases


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.integers(1, 10_000), min_size=0, max_size=6, unique=True).map(sorted),
    st.integers(0, 12_000),
)
def test_phase_at_matches_definition(cps: list[int], episode: int) -> None:
    s = Schedule(tuple(cps), (Phase(),) * (len(cps) + 1))
    assert s.phase_at(episode) == sum(1 for c in cps if c <= episode)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.integers(1, 10_000), min_size=1, max_size=6, unique=True).map(sorted),
    st.floats(1e-4, 10.0),
)
def test_scaled_stays_valid(cps: list[int], f: float) -> None:
    s = Schedule(tuple(cps), (Phase(),) * (len(cps) + 1)).scaled(f)
    assert all(b > a for a, b in zip(s.change_points, s.change_points[1:])) and s.change_points[0] >= 1
