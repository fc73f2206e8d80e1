"""`Patience`: renew only after an unbroken stuck state of `first` [s], twice as long each time."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from ltl_coord_core.stuck_discovery import Patience


def test_a_renewal_after_an_unbroken_stuck_state_then_twice_as_long():
    p = Patience(first=10.0)
    assert not p.due(0.0, True)
    assert not p.due(9.9, True)
    assert p.due(10.0, True)  # 10 s stuck
    assert p.renewals == 1
    assert not p.due(10.1, True)  # a new state begins: 20 s now
    assert not p.due(30.0, True)
    assert p.due(30.1, True)
    assert p.renewals == 2 and p.wait == 40.0


def test_a_break_in_the_stuck_state_starts_it_again():
    p = Patience(first=10.0)
    assert not p.due(0.0, True)
    assert not p.due(9.0, False)
    assert not p.due(9.5, True)
    assert not p.due(19.0, True)
    assert p.due(19.5, True)


@given(st.lists(st.tuples(st.floats(0.0, 5.0), st.booleans()), max_size=60), st.floats(0.5, 20.0))
def test_renewals_match_a_brute_force_replay(steps, first):
    """Against a second derivation: each renewal needs the samples since the last break or renewal
    to span at least first * 2**k."""
    p = Patience(first=first)
    now, since, k = 0.0, None, 0
    for dt, stuck in steps:
        now += dt
        expected = False
        if not stuck:
            since = None
        else:
            since = now if since is None else since
            if now - since >= first * 2**k:
                expected, k, since = True, k + 1, None
        assert p.due(now, stuck) == expected
    assert p.renewals == k
