"""End to end: spec-only scenes in, plans out, checked by the independent plan checker."""

import json
from dataclasses import replace
from pathlib import Path

import plancheck
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from filmplan.errors import InfeasibleError
from filmplan.generate import random_scene
from filmplan.pipeline import plan
from filmplan.planfile import TIMING_KEYS, plan_to_dict
from filmplan.scene import load_scene

SCENES = sorted(Path(__file__).parent.joinpath("scenes").glob("*.yaml"))


def _strip_timing(obj):
    if isinstance(obj, dict):
        return {k: _strip_timing(v) for k, v in obj.items() if k not in TIMING_KEYS}
    if isinstance(obj, list):
        return [_strip_timing(v) for v in obj]
    return obj


@pytest.fixture(scope="module", params=SCENES, ids=lambda p: p.stem)
def spec_plan(request):
    return plan_to_dict(plan(load_scene(request.param)))


def test_spec_scenes_are_collision_free_and_metrics_recompute(spec_plan):
    assert plancheck.check_structure(spec_plan) == []
    assert spec_plan["metrics"]["collisions"] == 0
    assert plancheck.compare(spec_plan) == []
    assert plancheck.recompute(spec_plan)["collisions"] == 0
    cert = spec_plan["metrics"]["certificate"]
    assert cert["ok"] is True and cert["violations"] == 0 and cert["min_obstacle_clearance"] > 0


def test_spec_scenes_cover_their_actors(spec_plan):
    # Every scene is built so that the actors can be filmed most of the time.
    assert spec_plan["metrics"]["coverage"] >= 0.6, spec_plan["scene"]


def test_one_assignment_per_drone_per_replan(spec_plan):
    n_drones = len(spec_plan["drones"])
    times = sorted({a["t"] for a in spec_plan["assignments"]})
    assert (
        len(spec_plan["assignments"])
        == n_drones * len(times)
        == n_drones * len(spec_plan["replans"])
    )
    for t in times:
        cells = [
            tuple(a["viewpoint"][:2])
            for a in spec_plan["assignments"]
            if a["t"] == t and a["viewpoint"] is not None
        ]
        assert len(cells) == len(set(cells)), "two drones on one viewpoint cell"


def test_same_scene_same_plan_byte_for_byte():
    scene = load_scene(SCENES[0])
    a = json.dumps(_strip_timing(plan_to_dict(plan(scene))), sort_keys=True)
    b = json.dumps(_strip_timing(plan_to_dict(plan(scene))), sort_keys=True)
    assert a == b


@pytest.mark.parametrize("method", ["ilp", "ring-greedy"])
@pytest.mark.parametrize("seed", [0, 1])
def test_random_scenes_both_methods(method, seed):
    sc = random_scene(3, 3, 0.1, size=16, seed=seed)
    sc = replace(
        sc, time=replace(sc.time, duration=10.0), planner=replace(sc.planner, assignment=method)
    )
    doc = plan_to_dict(plan(sc))
    assert doc["planner"]["assignment"] == method
    assert doc["metrics"]["collisions"] == 0
    assert plancheck.compare(doc) == []


def test_more_drones_use_spare_viewpoints_with_separation():
    doc = plan_to_dict(plan(load_scene(Path(__file__).parent / "scenes" / "more-drones.yaml")))
    first = [a for a in doc["assignments"] if a["t"] == 0.0]
    assert all(a["actor"] is not None for a in first), "spare drones left idle"
    assert {a["actor"] for a in first} == {"a1", "a2"}


@settings(max_examples=8)
@given(
    drones=st.integers(1, 4),
    actors=st.integers(1, 3),
    density=st.sampled_from([0.0, 0.1, 0.2]),
    actor_speed=st.sampled_from([0.5, 1.0, 2.5]),
    seed=st.integers(0, 10_000),
)
# An actor exactly on the edge of the field of view: metrics must use the written numbers.
@example(drones=1, actors=2, density=0.0, actor_speed=1.0, seed=81)
# A drone at rest that an actor walks over at 0.8 s: planned first, it gets away in time.
@example(drones=4, actors=3, density=0.1, actor_speed=2.5, seed=1)
# Drawn without the start test, the drone starts in a dead-end corridor that a faster
# actor walks down (see the test after this one); with it, elsewhere.
@example(drones=1, actors=3, density=0.2, actor_speed=2.5, seed=784)
# Found by fuzzing: a start whose only escape from a faster actor needs 95 % of the
# bounds, which the start test passed at the full bounds and no flight of the stage can
# fly (run over, 38 mm deep); the test now allows the dash's shares (ESCAPE_SHARE).
@example(drones=2, actors=3, density=0.2, actor_speed=2.5, seed=100)
def test_random_small_worlds_give_valid_plans(drones, actors, density, actor_speed, seed):
    try:
        sc = random_scene(drones, actors, density, size=12, seed=seed, actor_speed=actor_speed)
    except InfeasibleError:
        return  # the generator could not place everything on this map: nothing to plan
    sc = replace(sc, time=replace(sc.time, duration=8.0))
    doc = plan_to_dict(plan(sc))
    assert plancheck.check_structure(doc) == []
    assert plancheck.compare(doc) == []
    # Every drone starts with a way out of the actors' path, actors faster than the
    # drones (2.5 m/s) included: no contact is excused, and there is none.
    assert plancheck.actor_contacts(doc) == []
    assert doc["metrics"]["collisions"] == 0


def test_a_drone_in_a_dead_end_corridor_gets_out_before_a_faster_actor_comes():
    # The drone rests in a one-cell dead-end corridor that an actor at 2.5 m/s (the
    # drone: 2 m/s) walks down from 0.8 s; the way out is 2 m along the corridor and
    # two turns. Only a reference near the full bounds gets it out in time: it is
    # urgent, and its route's boxes follow the fast reference.
    sc = random_scene(1, 3, 0.2, size=12, seed=784, actor_speed=2.5, safe_starts=False)
    sc = replace(sc, time=replace(sc.time, duration=8.0))
    doc = plan_to_dict(plan(sc))
    assert plancheck.actor_contacts(doc) == []
    assert doc["metrics"]["collisions"] == 0 and doc["metrics"]["certificate"]["ok"]
    sources = doc["metrics"]["trajectory_sources"]
    assert sources.get("uncertified", 0) == 0 and "held" not in sources
    fd = plancheck.dynamics(doc)
    assert (fd["speed_violations"], fd["accel_violations"]) == (0, 0)


# --------------------------------------------------------------------------- dynamics
SOURCES = {"qp", "qp_scp", "stretched", "refined", "rerouted", "held", "escape", "dash"}
RANDOM = [(2, 2, 0.1, 0), (3, 2, 0.15, 1), (2, 1, 0.2, 2)]  # drones, actors, density, seed


def _random(drones, actors, density, seed, trajectory="smooth"):
    sc = random_scene(drones, actors, density, size=12, seed=seed)
    return replace(
        sc,
        time=replace(sc.time, duration=8.0),
        planner=replace(sc.planner, trajectory=trajectory),
    )


@pytest.fixture(scope="module")
def random_plans():
    """(smooth, linear) plan documents of every RANDOM scene."""
    return [
        (plan_to_dict(plan(_random(*p))), plan_to_dict(plan(_random(*p, trajectory="linear"))))
        for p in RANDOM
    ]


def _check_smooth_dynamics(doc):
    assert doc["metrics"]["collisions"] == 0
    assert doc["metrics"]["certificate"]["ok"] is True
    fd = plancheck.dynamics(doc)
    assert (fd["speed_violations"], fd["accel_violations"]) == (0, 0), fd["per_drone"]
    dyn = doc["metrics"]["dynamics"]
    assert dyn["source"] == "splines"
    assert (dyn["speed_violations"], dyn["accel_violations"]) == (0, 0)
    # Finite differences are means of the flown speed and acceleration, so they cannot
    # exceed the dense maximum the planner reports (up to its 24-a-step grid).
    assert fd["max_speed"] <= dyn["max_speed"] * (1 + 1e-3) + 1e-4
    assert fd["max_accel"] <= dyn["max_accel"] * (1 + 1e-3) + 1e-3
    assert dyn["max_speed"] <= doc["drones"][0]["max_speed"]
    assert dyn["max_accel"] <= doc["drones"][0]["max_accel"]
    assert dyn["rms_jerk"] > 0
    sources = doc["metrics"]["trajectory_sources"]
    assert set(sources) <= SOURCES | {"uncertified"}
    flights = sum(n for k, n in sources.items() if k != "uncertified")
    assert flights == len(doc["drones"]) * len(doc["replans"])
    assert sources.get("uncertified", 0) == 0


def test_spec_scenes_fly_within_their_bounds(spec_plan):
    _check_smooth_dynamics(spec_plan)


def test_random_scenes_fly_within_their_bounds(random_plans):
    for smooth, linear in random_plans:
        _check_smooth_dynamics(smooth)
        dyn = linear["metrics"]["dynamics"]
        assert dyn["source"] == "samples"
        assert linear["metrics"]["trajectory_sources"] == {}
        fd = plancheck.dynamics(linear)
        # Both from the same samples: the maxima agree.
        assert fd["max_speed"] == pytest.approx(dyn["max_speed"], rel=1e-6)
        assert fd["max_accel"] == pytest.approx(dyn["max_accel"], rel=1e-6)


def test_linear_flight_breaks_the_acceleration_bound(random_plans):
    # So the check above can fail: linear flight turns and stops in no time.
    found = [plancheck.dynamics(linear)["accel_violations"] for _, linear in random_plans]
    assert max(found) > 0, found


def test_plan_reports_each_re_plan_to_its_progress_hook():
    sc = random_scene(2, 2, 0.05, size=12, seed=3)
    calls = []
    p = plan(sc, progress=lambda done, total: calls.append((done, total)))
    n = len(p.execution.replans)
    assert n > 1 and calls == [(k, n) for k in range(1, n + 1)]
