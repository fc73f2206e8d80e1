"""Injected event faults (`ltl_coord_core.event_faults`) and the protocol's recovery, without DDS.

- the parser: accepted forms and the exact error messages;
- the injector: loss, duplication, delay and hold-back rates of a seeded stream within binomial
  bounds (4 sigma), delays within their bounds, the fair-loss bound, determinism;
- re-publication: every message reaches a receiver at least once, within `recovery_bound()`;
- AgentCore: the order events are applied in does not depend on the order they are delivered in;
- a lockstep team of AgentCores (tests/lockstep_harness.py) whose event deliveries go through the
  injector (delayed, lost and re-published, duplicated, held back) applies every turn exactly once
  and in order, never waits longer than the recovery bound, and reproduces the fault-free
  in-process run bit for bit (hypothesis over the fault settings).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lockstep_harness import close_step, deliver, samples_of
from ltl_coord_core.agent_core import AgentCore, SensingSample, StateSample
from ltl_coord_core.event_faults import (
    MAX_CONSECUTIVE_DROPS,
    MAX_DELAY,
    REORDER_HOLD,
    REPUBLISH_COPIES,
    REPUBLISH_PERIOD,
    EventFaults,
    EventFaultsError,
    EventInjector,
    Republisher,
    parse_event_faults,
    recovery_bound,
)
from ltl_coord_core.planning import plan_team
from ltl_coord_core.scenario import load_scenario
from ltl_coord_core.sim.inprocess import run_inprocess
from ltl_coord_core.sim.stepper import TeamStepper

FAST = Path(__file__).resolve().parent / "data" / "fast_events.yaml"
DURATION = 4.0  # [s]: seven goal events of the fast-events scenario


# -- parser ------------------------------------------------------------------------------------


def test_parse_accepts_any_subset_in_any_order():
    assert parse_event_faults("") == EventFaults()
    assert not parse_event_faults("  ").active
    f = parse_event_faults("delay=0.05,drop=0.2,dup=0.1,reorder=0.1,seed=3")
    assert f == EventFaults(delay=0.05, drop=0.2, dup=0.1, reorder=0.1, seed=3) and f.active
    assert parse_event_faults(" seed = 7 , drop=0.5") == EventFaults(drop=0.5, seed=7)
    assert parse_event_faults(f.to_text()) == f
    assert parse_event_faults("delay=1") == EventFaults(delay=MAX_DELAY)
    assert not parse_event_faults("seed=5").active


@pytest.mark.parametrize(
    "text, key, message",
    [
        ("drop=1", "drop", "event faults: drop=1.0 is out of range; allowed: 0 <= drop < 1"),
        ("drop=-0.1", "drop", "event faults: drop=-0.1 is out of range; allowed: 0 <= drop < 1"),
        ("drop=nan", "drop", "event faults: drop=nan is out of range; allowed: 0 <= drop < 1"),
        ("delay=1.5", "delay", "event faults: delay=1.5 is out of range; allowed: 0 <= delay <= 1 [s]"),
        ("delay=inf", "delay", "event faults: delay=inf is out of range; allowed: 0 <= delay <= 1 [s]"),
        ("dup=2", "dup", "event faults: dup=2.0 is out of range; allowed: 0 <= dup <= 1"),
        ("reorder=-1", "reorder", "event faults: reorder=-1.0 is out of range; allowed: 0 <= reorder <= 1"),
        (
            "seed=-1",
            "seed",
            "event faults: seed=-1 is out of range; allowed: integer 0 <= seed <= 4294967295",
        ),
        (
            "seed=1.5",
            "seed",
            "event faults: seed='1.5' is not an integer; allowed: integer 0 <= seed <= 4294967295",
        ),
        ("drop=lots", "drop", "event faults: drop='lots' is not a number; allowed: 0 <= drop < 1"),
        ("lag=0.1", "lag", "event faults: unknown key 'lag' (keys: delay, drop, dup, reorder, seed)"),
        ("drop=0.1,drop=0.2", "drop", "event faults: key 'drop' given twice"),
        ("drop", "", "event faults: 'drop' is not key=value (keys: delay, drop, dup, reorder, seed)"),
        ("drop=0.1,", "", "event faults: '' is not key=value (keys: delay, drop, dup, reorder, seed)"),
        ("=3", "", "event faults: '=3' is not key=value (keys: delay, drop, dup, reorder, seed)"),
    ],
)
def test_parse_errors_name_the_key_and_the_allowed_range(text, key, message):
    with pytest.raises(EventFaultsError) as err:
        parse_event_faults(text)
    assert str(err.value) == message
    assert err.value.key == key
    assert isinstance(err.value, ValueError)


def test_the_dataclass_checks_its_ranges_too():
    with pytest.raises(EventFaultsError, match=r"drop=1.0 is out of range"):
        EventFaults(drop=1.0)
    with pytest.raises(EventFaultsError, match="seed=True is not an integer"):
        EventFaults(seed=True)


# -- injector ------------------------------------------------------------------------------------


def _drain_with_times(inj: EventInjector) -> list[tuple[float, object]]:
    """Every queued copy with its due time, in delivery order."""
    out = []
    while (t := inj.next_due()) is not None:
        out.extend((t, m) for m in inj.due(t))
    return out


def _within(count: int, n: int, p: float) -> bool:
    """count/n within 4 binomial standard deviations of p."""
    return abs(count - n * p) <= 4.0 * math.sqrt(n * p * (1.0 - p)) + 1e-9


def test_injector_rates_and_delays_stay_within_their_bounds():
    f = EventFaults(delay=0.05, drop=0.2, dup=0.1, reorder=0.1, seed=3)
    inj: EventInjector[int] = EventInjector(f, stream=1)
    n = 20000
    for i in range(n):
        inj.push(float(i), i, key=i)  # 1 s apart: delays never mix two pushes
    s = inj.stats
    assert s.received == n and s.forced == 0
    assert _within(s.dropped, n, 0.2)
    survivors = n - s.dropped
    assert _within(s.duplicated, survivors, 0.1)
    copies = survivors + s.duplicated
    assert _within(s.held, copies, 0.1)
    got = _drain_with_times(inj)
    assert len(got) == copies == s.delivered
    extra = np.array([t - m for t, m in got])  # push time of message m is m [s]
    held = extra >= REORDER_HOLD - 1e-12
    assert held.sum() == s.held
    assert np.all((extra[~held] >= 0) & (extra[~held] <= 0.05 + 1e-12))
    assert np.all((extra[held] >= REORDER_HOLD) & (extra[held] <= REORDER_HOLD + 0.05 + 1e-12))
    # uniform on [0, 0.05]: mean 0.025, standard deviation 0.05 / sqrt(12)
    plain = extra[~held]
    assert abs(plain.mean() - 0.025) <= 4.0 * 0.05 / math.sqrt(12.0 * len(plain))
    counts = np.bincount([m for _, m in got], minlength=n)
    assert counts.max() == 2 and (counts == 2).sum() == s.duplicated


def test_injector_is_deterministic_for_a_seed_and_stream():
    f = EventFaults(delay=0.2, drop=0.3, dup=0.3, reorder=0.3, seed=11)

    def run(stream, seed=11):
        inj = EventInjector(EventFaults(delay=0.2, drop=0.3, dup=0.3, reorder=0.3, seed=seed), stream)
        for i in range(300):
            inj.push(i * 0.01, i, key=i)
        return _drain_with_times(inj)

    assert run(1) == run(1)
    assert run(1) != run(2)
    assert run(1) != run(1, seed=12)
    assert f.active


def test_no_faults_deliver_everything_at_once_in_order():
    inj: EventInjector[int] = EventInjector(EventFaults(), stream=4)
    for i in range(5):
        inj.push(1.0, i, key=i)
    assert inj.due(1.0) == [0, 1, 2, 3, 4] and len(inj) == 0


def test_one_message_is_never_lost_more_than_the_fair_loss_bound_in_a_row():
    inj: EventInjector[int] = EventInjector(EventFaults(drop=0.999, seed=5), stream=2)
    delivered_at = []
    for i in range(10 * (MAX_CONSECUTIVE_DROPS + 1)):
        inj.push(float(i), i, key="same message")
        delivered_at.extend(inj.due(float(i)))
    gaps = np.diff([-1] + delivered_at)
    assert len(delivered_at) >= 10 and gaps.max() <= MAX_CONSECUTIVE_DROPS + 1
    assert inj.stats.forced >= 1


@settings(max_examples=60, deadline=None)
@given(
    drop=st.floats(0.0, 0.999),
    delay=st.floats(0.0, MAX_DELAY),
    dup=st.floats(0.0, 1.0),
    reorder=st.floats(0.0, 1.0),
    seed=st.integers(0, 2**32 - 1),
    stream=st.integers(1, 8),
    gaps=st.lists(st.floats(0.0, 0.3), min_size=1, max_size=12),
)
def test_every_message_arrives_at_least_once_after_re_publication(
    drop, delay, dup, reorder, seed, stream, gaps
):
    faults = EventFaults(delay=delay, drop=drop, dup=dup, reorder=reorder, seed=seed)
    link: EventInjector[int] = EventInjector(faults, stream)
    repub: Republisher[int] = Republisher()
    sent = {}
    t = 0.0
    for i, gap in enumerate(gaps):
        t += gap
        sent[i] = t
    first_arrival: dict[int, float] = {}
    now, tick = 0.0, 0.001
    end = max(sent.values()) + recovery_bound() + 4 * tick
    pending = sorted(sent.items(), key=lambda kv: kv[1])
    while now <= end:
        while pending and pending[0][1] <= now:
            i, _ = pending.pop(0)
            link.push(now, i, key=i)
            repub.add(now, i)
        for i in repub.due(now):
            link.push(now, i, key=i)
        for i in link.due(now):
            first_arrival.setdefault(i, now)
        now += tick
    assert set(first_arrival) == set(sent)
    for i, t0 in sent.items():
        # each of the three queues (push, re-publication, delivery) is looked at once per tick
        assert first_arrival[i] - t0 <= recovery_bound() + 4 * tick
    assert len(repub) == 0


def test_republisher_repeats_each_event_a_bounded_number_of_times():
    repub: Republisher[str] = Republisher(period=0.5, copies=3)  # binary-exact times
    repub.add(0.0, "e0")
    repub.add(0.25, "e1")
    times: dict[str, list[float]] = {"e0": [], "e1": []}
    for i in range(1, 40):
        for m in repub.due(i * 0.125):
            times[m].append(i * 0.125)
    assert times == {"e0": [0.5, 1.0, 1.5], "e1": [0.75, 1.25, 1.75]}
    assert repub.next_due() is None
    assert REPUBLISH_COPIES >= MAX_CONSECUTIVE_DROPS  # the recovery argument of the module doc
    assert recovery_bound() == pytest.approx(REPUBLISH_COPIES * REPUBLISH_PERIOD + MAX_DELAY + REORDER_HOLD)


# -- AgentCore -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def fast():
    return load_scenario(FAST)


@pytest.fixture(scope="module")
def fast_plans(fast):
    return plan_team(fast)


@pytest.fixture(scope="module")
def fast_reference(fast, fast_plans):
    return run_inprocess(fast, duration=DURATION, plans=fast_plans)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_application_order_does_not_depend_on_delivery_order(fast, fast_plans, fast_reference, data):
    events = [(round(e.time / 0.01), e) for e in fast_reference.events]
    assert len(events) >= 4
    order = data.draw(st.permutations(events + data.draw(st.lists(st.sampled_from(events), max_size=6))))
    aid = data.draw(st.sampled_from([1, 2, 3]))
    core = AgentCore.from_scenario(fast, aid, fast_plans[aid])
    for step, ev in order:
        assert core.offer_event(ev, step) == []
    k = events[-1][0] + 1
    x0 = np.array(fast.agent(aid).initial_position, dtype=float)
    core.offer_state(StateSample(aid, k, x0, np.zeros(3), len(events)))
    outs = core.offer_sensing(
        SensingSample(aid, k, (), np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros((0, 3)))
    )
    assert [o.step for o in outs] == [k]
    applied = core.hybrid.applied_events
    assert [e.turn for e in applied] == list(range(len(events))) and not core.conflicts
    assert list(applied) == [e for _, e in events]
    # the hybrid state after the same events in turn order (Algorithm 1 by hand: kappa advances
    # once per event, s once per own event)
    n = len(fast.agents)
    assert outs[0].kappa == len(events) % n + 1
    own = sum(ev.agent == aid for _, ev in events)
    plan = fast_plans[aid]
    total = len(plan.prefix) + len(plan.suffix)
    s = 0
    for _ in range(own):
        s = s + 1 if s + 1 < total else len(plan.prefix)
    assert outs[0].plan_index == s


def _lockstep_with_faults(scenario, plans, faults: EventFaults, duration: float, step_wall: float):
    """A lockstep team whose event deliveries pass through one injector per receiving agent, on a
    virtual steady clock: `step_wall` [s] per control step, plus the time spent waiting (in ticks)
    for deliveries that the barrier needs. Emitters re-publish when losses are injected, as the
    agent node does. Returns the stepper, the cores, their application traces and the longest wait."""
    ids = [a.id for a in scenario.agents]
    cores = {aid: AgentCore.from_scenario(scenario, aid, plans[aid]) for aid in ids}
    links = {aid: EventInjector(faults, stream=aid) for aid in ids}
    repubs = {aid: Republisher() for aid in ids} if faults.drop else {}
    sim = TeamStepper(scenario, duration=duration)
    published = []
    clock = {"now": 0.0}
    tick = 0.002  # [s]
    longest_wait = 0.0

    def send(message):
        step, ev = message
        for aid in ids:
            links[aid].push(clock["now"], message, key=(ev.turn, ev.agent, step))

    def take(aid, outs, answers):
        for out in outs:
            answers[aid] = out
            if out.event is not None:
                message = (out.step, out.event)
                published.append(message)
                send(message)
                if repubs:
                    repubs[aid].add(clock["now"], message)

    def pump(answers):
        now = clock["now"]
        for aid in ids:
            for message in repubs[aid].due(now) if repubs else ():
                send(message)
        for aid in ids:
            for message in links[aid].due(now):
                take(aid, deliver(cores[aid], "event", message), answers)

    while True:
        answers = {}
        pump(answers)
        for r, aid in enumerate(ids):
            state, sensing = samples_of(sim, r)
            take(aid, deliver(cores[aid], "state", state), answers)
            take(aid, deliver(cores[aid], "sensing", sensing), answers)
        t_step = clock["now"]
        while len(answers) < len(ids):
            clock["now"] += tick
            assert clock["now"] - t_step <= recovery_bound() + 4 * tick, f"stalled at step {sim.k}"
            pump(answers)
        longest_wait = max(longest_wait, clock["now"] - t_step)
        if close_step(sim, answers):
            break
        clock["now"] += step_wall
    for step, ev in published:
        sim.record_event(ev, step)
    # the turns each agent applied, in the order Algorithm 1 applied them
    traces = {aid: [e.turn for e in cores[aid].hybrid.applied_events] for aid in ids}
    return sim, cores, traces, longest_wait


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    delay=st.floats(0.0, 0.3),
    drop=st.floats(0.0, 0.9),
    dup=st.floats(0.0, 1.0),
    reorder=st.floats(0.0, 1.0),
    seed=st.integers(0, 2**32 - 1),
    step_wall=st.sampled_from([0.0005, 0.002, 0.01]),
)
def test_lockstep_team_with_event_faults_equals_the_fault_free_run(
    fast, fast_plans, fast_reference, delay, drop, dup, reorder, seed, step_wall
):
    faults = EventFaults(delay=delay, drop=drop, dup=dup, reorder=reorder, seed=seed)
    sim, cores, traces, _ = _lockstep_with_faults(fast, fast_plans, faults, DURATION, step_wall)
    ref = fast_reference
    assert len(ref.events) >= 4
    assert [e.to_json() for e in sim.event_list()] == [e.to_json() for e in ref.events]
    traj = sim.trajectory()
    for key in ("x", "v", "u", "a_hat", "mode", "kappa", "plan_index"):
        np.testing.assert_array_equal(traj[key], ref.trajectory[key], err_msg=key)
    # every agent applied turns 0, 1, 2, ... once each: all events of the steps it answered
    needed = sim.events_emitted
    for aid, core in cores.items():
        assert not core.conflicts, core.conflicts
        assert traces[aid][:needed] == list(range(needed)), (aid, traces[aid])
        assert traces[aid] == list(range(len(traces[aid])))
    summary = sim.summary(1.0, fast_plans, {}, backend="inprocess")
    assert summary["kappa_divergence"] == 0 and summary["active_overlap_steps"] == 0


def test_heavy_losses_only_slow_a_lockstep_step_by_the_recovery_bound(fast, fast_plans, fast_reference):
    faults = EventFaults(delay=0.1, drop=0.9, dup=0.2, reorder=0.5, seed=1)
    sim, _, _, longest = _lockstep_with_faults(fast, fast_plans, faults, DURATION, 0.002)
    assert [e.to_json() for e in sim.event_list()] == [e.to_json() for e in fast_reference.events]
    assert REPUBLISH_PERIOD <= longest <= recovery_bound() + 4 * 0.002  # 4 ticks of the harness


# -- command line ---------------------------------------------------------------------------------


def test_fault_spec_events_kind_and_its_errors():
    from ltl_coord_cli.errors import CliError
    from ltl_coord_cli.launch.fault_spec import EventFaultSpec, parse_fault

    f = parse_fault("events:delay=0.05,drop=0.2,dup=0.1,reorder=0.1,seed=3")
    assert isinstance(f, EventFaultSpec)
    assert f.faults == EventFaults(delay=0.05, drop=0.2, dup=0.1, reorder=0.1, seed=3)
    assert parse_event_faults(f.parameter) == f.faults
    for text, message in (
        (
            "events:drop=1",
            "--fault 'events:drop=1': event faults: drop=1.0 is out of range; allowed: 0 <= drop < 1",
        ),
        ("events", "--fault 'events': expected events:delay=S,drop=P,dup=P,reorder=P,seed=N (any subset)"),
        (
            "events:lag=2",
            "--fault 'events:lag=2': event faults: unknown key 'lag' (keys: delay, drop, dup, reorder, seed)",
        ),
    ):
        with pytest.raises(CliError) as err:
            parse_fault(text)
        assert str(err.value) == message


def test_agent_command_passes_the_event_faults_parameter_only_when_set():
    from ltl_coord_cli.launch.node_commands import agent_command

    plain = agent_command(2, Path("/s.yaml"), "realtime")
    assert not any("event_faults" in a for a in plain)
    with_faults = agent_command(2, Path("/s.yaml"), "realtime", event_faults="drop=0.2,seed=1")
    assert with_faults[: len(plain)] == plain
    assert with_faults[len(plain) :] == ["-p", "event_faults:='drop=0.2,seed=1'"]


# -- realtime hand-over (no barrier) -------------------------------------------------------------


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    delay=st.floats(0.0, MAX_DELAY),
    drop=st.floats(0.0, 0.95),
    dup=st.floats(0.0, 1.0),
    reorder=st.floats(0.0, 1.0),
    seed=st.integers(0, 2**32 - 1),
    dwell=st.lists(st.floats(0.0, 0.5), min_size=6, max_size=6),
)
def test_realtime_hand_overs_keep_at_most_one_active_agent_and_end_within_the_bound(
    fast, fast_plans, delay, drop, dup, reorder, seed, dwell
):
    """Algorithm 1 without the lockstep barrier: the agent that holds the turn reaches its goal
    after a dwell [s] and emits the event (applied by itself at once), the others receive it through
    their faulty links and the emitter's re-publications. At every instant at most one agent is
    active; a hand-over (none active) ends within the recovery bound; every agent applies turns
    0, 1, 2, ... once each."""
    from ltl_coord_core.control.hybrid import HybridAgent

    faults = EventFaults(delay=delay, drop=drop, dup=dup, reorder=reorder, seed=seed)
    n = len(fast.agents)
    priorities = {a.id: a.priority for a in fast.agents}
    agents = {
        a.id: HybridAgent.from_plan(a.id, a.priority, n, a.radius, fast_plans[a.id], priorities)
        for a in fast.agents
    }
    traces = {aid: [] for aid in agents}
    links = {aid: EventInjector(faults, stream=aid) for aid in agents}
    repubs = {aid: Republisher() for aid in agents}

    def apply(aid, ev):
        before = agents[aid].turn
        agents[aid].apply_event(ev)
        traces[aid].extend(range(before, agents[aid].turn))

    def send(now, ev):
        for aid in agents:
            links[aid].push(now, ev, key=ev.turn)

    tick = 0.002  # [s]
    now, reached_at, gap_start, longest_gap, emitted = 0.0, {}, None, 0.0, 0
    while emitted < len(dwell) or any(len(q) for q in links.values()) or any(len(r) for r in repubs.values()):
        now += tick
        for r in repubs.values():
            for ev in r.due(now):
                send(now, ev)
        for aid, link in links.items():
            for ev in link.due(now):
                apply(aid, ev)
        active = [aid for aid, h in agents.items() if h.active]
        assert len(active) <= 1, (now, active)
        if active and emitted < len(dwell):
            aid = active[0]
            h = agents[aid]
            since = reached_at.setdefault(h.turn, now)
            if now - since >= dwell[emitted]:
                ev = h.make_event(now, h.goal.position)
                apply(aid, ev)
                send(now, ev)
                repubs[aid].add(now, ev)
                emitted += 1
        if not active and emitted < len(dwell):
            gap_start = now if gap_start is None else gap_start
            longest_gap = max(longest_gap, now - gap_start)
        else:
            gap_start = None
        assert now < 60.0, "the run did not finish"
    assert longest_gap <= recovery_bound() + 4 * tick
    for aid, h in agents.items():
        assert traces[aid] == list(range(len(dwell))) and not h.conflicts, (aid, traces[aid])
