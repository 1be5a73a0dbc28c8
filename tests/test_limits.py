"""The resource estimate of ``filmplan.limits``: cheap, finite, monotone, and used at load."""

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from filmplan.limits import (
    DEFAULT_MAX_MEMORY_GB,
    DEFAULT_MAX_TIME_S,
    MEMORY_COEFFICIENTS,
    MEMORY_TERMS,
    TIME_COEFFICIENTS,
    TIME_TERMS,
    Limits,
    check_limits,
    estimate,
    estimate_map,
    estimate_scene,
    scene_sizes_of,
)
from filmplan.scene import load_scene

HERE = Path(__file__).parent
SHIPPED = [
    HERE.parent / "filmplan" / "data" / "demo.yaml",
    *sorted((HERE / "scenes").glob("*.yaml")),
]


def test_every_term_has_a_coefficient():
    assert [t[0] for t in TIME_TERMS] == list(TIME_COEFFICIENTS)
    assert [t[0] for t in MEMORY_TERMS] == list(MEMORY_COEFFICIENTS)
    assert all(c >= 0 for c in (*TIME_COEFFICIENTS.values(), *MEMORY_COEFFICIENTS.values()))


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_scenes_are_well_within_the_defaults(path):
    est = estimate_scene(load_scene(path))
    assert est.time_s < DEFAULT_MAX_TIME_S / 10 and est.memory_bytes < DEFAULT_MAX_MEMORY_GB * 1e8
    assert check_limits(est, Limits()) is None


@pytest.mark.parametrize(
    "change",
    [
        {"cells": 10**4},
        {"drones": 10},
        {"actors": 10},
        {"duration": 300.0},
        {"dt": 0.25},
        {"horizon": 40.0},
        {"replan_every": 0.5},
        {"yaw_bins": 64},
    ],
)
def test_more_of_anything_costs_more(change):
    base = dict(cells=400, drones=3, actors=3)
    small, big = estimate(scene_sizes_of(**base)), estimate(scene_sizes_of(**{**base, **change}))
    assert big.time_s > small.time_s
    assert big.memory_bytes >= small.memory_bytes


@settings(max_examples=100)
@given(
    cells=st.one_of(st.integers(1, 10**400), st.floats(1, 1e308)),
    drones=st.integers(1, 10**30),
    actors=st.integers(1, 10**30),
    dt=st.floats(1e-300, 1e3),
    duration=st.floats(1e-3, 1e308),
    yaw_bins=st.integers(1, 10**20),
    cell_size=st.floats(1e-300, 1e300),
)
def test_absurd_sizes_give_finite_estimates(
    cells, drones, actors, dt, duration, yaw_bins, cell_size
):
    est = estimate(
        scene_sizes_of(
            cells=cells,
            drones=drones,
            actors=actors,
            dt=dt,
            horizon=dt,
            replan_every=dt,
            duration=duration,
            yaw_bins=yaw_bins,
            cell_size=cell_size,
        )
    )
    assert 0 < est.time_s < float("inf") and 0 < est.memory_bytes < float("inf")
    assert est.time_parts[0][1] >= est.time_parts[-1][1]


def test_a_huge_map_is_refused_from_its_size_alone():
    key, rule = check_limits(estimate_map(100_000, 100_000), Limits(), what="map (100000 x 100000)")
    assert key == "planner.limits.max_memory_gb"
    assert rule.startswith("exceeded: estimated peak memory ") and "most of it grid" in rule
    assert check_limits(estimate_map(64, 64), Limits()) is None
    assert (
        check_limits(estimate_map(10**6, 10**6), Limits(max_memory_gb=None, max_time_s=None))
        is None
    )


def test_the_time_limit_names_its_largest_part():
    est = estimate(scene_sizes_of(cells=4096, drones=50, actors=50, duration=3600.0))
    key, rule = check_limits(est, Limits())
    assert key == "planner.limits.max_time_s" and "most of it assignment" in rule
    assert " h)" in rule  # an hours-long estimate is also given in hours
