"""Fuzz of scenario files: mutated valid scenarios (a leaf replaced by an extreme or ill-typed
value, a key dropped or added) and raw YAML text. Loading either returns a scenario whose every
number lies in its stated range, or raises `ScenarioError`: never another exception.

The default test draws 2,000 examples (parse and validate only, no runs); the `slow` one 20,000.
"""

from __future__ import annotations

import copy
import math
from datetime import timedelta

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ltl_coord_core import scenario as sc
from ltl_coord_core.scenario import ScenarioError, parse_scenario
from test_scenario import base

LEAVES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e308, -1e308, 1e-308, 5e-324, 2**32, 2**32 - 1, -1, 1e6, 1e4 + 1]),
    st.text(max_size=12),
    st.lists(st.floats(allow_nan=False), max_size=4),
    st.dictionaries(
        st.sampled_from(["random", "acceleration", "x"]),
        st.lists(st.floats(allow_nan=False, width=32), max_size=3),
        max_size=2,
    ),
)


def _paths(node, prefix=()):
    """Every (path to a container, key) in the document."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield prefix, k
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield prefix, i
            yield from _paths(v, prefix + (i,))


@st.composite
def mutated(draw) -> str:
    doc = copy.deepcopy(base())
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_paths(doc))
        where, key = draw(st.sampled_from(paths))
        parent = doc
        for step in where:
            parent = parent[step]
        action = draw(st.sampled_from(["replace", "replace", "replace", "drop", "add"]))
        if action == "replace":
            parent[key] = draw(LEAVES)
        elif action == "drop":
            del parent[key]
        elif isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=6))] = draw(LEAVES)
        else:
            parent.append(draw(LEAVES))
    return yaml.safe_dump(doc, sort_keys=False)


RAW = st.one_of(
    st.text(max_size=200),
    st.builds(
        lambda a, b: a + b,
        st.sampled_from(["points: ", "agents:\n  - ", "{", "[", "&a x: *a\n", "simulation: {seed: "]),
        st.text(max_size=40),
    ),
)


def _within(value: float, rng: tuple[float, float, str]) -> bool:
    return math.isfinite(value) and rng[0] <= value <= rng[1]


def _check(text: str) -> None:
    try:
        s = parse_scenario(text)
    except ScenarioError:
        return
    sim = s.simulation
    assert 0 < sim.duration <= sc.DURATION[1] and _within(sim.control_period, sc.PERIOD)
    assert _within(sim.a_hat0, sc.A_HAT0) and 0 <= sim.seed <= sc.UINT32_MAX
    for a in s.agents:
        assert 1 <= a.id <= sc.UINT32_MAX and 0 < a.radius <= sc.RADIUS[1] and 0 < a.d_con <= sc.D_CON[1]
        assert _within(a.alpha, sc.ALPHA) and _within(a.w1, sc.W1) and _within(a.w2, sc.W2)
        assert all(_within(float(c), sc.COORDINATE) for c in a.initial_position)
        assert all(
            math.isfinite(float(g)) and abs(float(g)) <= sc.FORCE[1] * sc.INERTIA[1] for g in a.gravity
        )
    gains = dict(vars(s.gains))
    assert gains.pop("adaptation") in sc.ADAPTATION_LAWS
    for gain in gains.values():
        assert 0 < gain <= sc.GAIN[1]
    for a in s.agents:
        assert (a.a_bar is None) == (s.gains.adaptation == "paper")
        assert a.a_bar is None or sim.a_hat0 < a.a_bar < math.inf


_SETTINGS = dict(
    deadline=timedelta(seconds=5),
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
    database=None,
)


@settings(max_examples=1500, **_SETTINGS)
@given(mutated())
def test_mutated_scenarios_only_raise_scenario_error(text):
    _check(text)


@settings(max_examples=500, **_SETTINGS)
@given(RAW)
def test_raw_text_only_raises_scenario_error(text):
    _check(text)


@pytest.mark.slow
@settings(max_examples=20_000, **{**_SETTINGS, "derandomize": False})
@given(st.one_of(mutated(), RAW))
def test_scenario_fuzz_soak(text):
    _check(text)
