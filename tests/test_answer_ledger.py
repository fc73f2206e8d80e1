"""What became of each realtime observation (`ltl_coord_core.sim.answer_ledger`), from scripted
step sequences counted by hand."""

from __future__ import annotations

from ltl_coord_core.sim.answer_ledger import AnswerLedger


def _counts(led: AnswerLedger, row: int) -> tuple[int, int, int, int, int]:
    return (
        int(led.on_time[row]),
        int(led.late[row]),
        int(led.lost[row]),
        int(led.skipped[row]),
        led.open(row),
    )


def test_a_gap_answered_on_time_is_lost_and_late_answers_are_late():
    led = AnswerLedger(2)
    for step in range(6):
        led.served(0, step)
    assert led.answered(0, 0, late=False) == 0
    # steps 1 and 2 never answered; 3 answered on time: they were lost on the link
    assert led.answered(0, 3, late=False) == 2
    assert led.answered(0, 4, late=True) == 0
    assert _counts(led, 0) == (2, 1, 2, 0, 1)
    assert _counts(led, 1) == (0, 0, 0, 0, 0)


def test_a_gap_answered_late_is_skipped_not_lost():
    """A slow agent takes only the newest observation: what it never took is overload."""
    led = AnswerLedger(1)
    for step in range(7):
        led.served(0, step)
    assert led.answered(0, 3, late=True) == 0
    assert led.answered(0, 6, late=True) == 0
    assert _counts(led, 0) == (0, 2, 0, 5, 0)


def test_repeats_resends_and_steps_never_served_change_nothing():
    led = AnswerLedger(1)
    led.served(0, 0)
    led.served(0, 0)  # the same observation sent again (a resume request)
    led.served(0, 2)  # the simulator caught up past step 1: never sent
    assert led.answered(0, 0, late=False) == 0
    assert led.answered(0, 0, late=False) == 0  # a repeat
    assert led.answered(0, 1, late=True) == 0  # a step not sent (open is 2): nothing
    assert _counts(led, 0) == (1, 0, 0, 0, 1)
    assert led.answered(0, 2, late=False) == 0
    assert _counts(led, 0) == (2, 0, 0, 0, 0)


def test_a_restarted_agent_does_not_answer_its_former_process_s_observations():
    led = AnswerLedger(1)
    for step in range(4):
        led.served(0, step)
    led.forget(0)
    led.served(0, 4)
    assert led.answered(0, 4, late=False) == 0
    assert _counts(led, 0) == (1, 0, 0, 0, 0)


def test_the_benchmark_s_binomial_expectation_matches_a_simulated_lossy_round_trip():
    """Monte Carlo of the virtual hosts' loss: every datagram is dropped on its sender's output
    and on its receiver's input, each with probability p; an observation and its command make
    four such trials."""
    import numpy as np

    from ltl_coord_cli.bench.multihost import expected_lost_share

    rng = np.random.default_rng(7)
    n = 200_000
    for percent in (5.0, 20.0):
        p = percent / 100.0
        dropped = rng.random((n, 4)) < p  # sim out, agent in, agent out, sim in
        share = float(dropped.any(axis=1).mean())
        sigma = (share * (1 - share) / n) ** 0.5
        assert abs(share - expected_lost_share(percent)) < 4 * sigma, (percent, share)


def test_the_commands_count_tells_lost_commands_from_lost_observations():
    """Steps 1-4 lost: the agent received 1 and 3 (it counts their commands, 2 and 3) but not 2
    and 4; step 5's command (count 4) arrives on time: 2 lost commands, 2 lost observations."""
    led = AnswerLedger(1)
    for step in range(7):
        led.served(0, step)
    assert led.answered(0, 0, late=False, sent=1) == 0
    assert led.answered(0, 5, late=False, sent=4) == 4
    assert (int(led.lost_commands[0]), int(led.lost_observations[0])) == (2, 2)
    # a command without a count: its gap's losses are lost observations
    assert led.answered(0, 6, late=False, sent=0) == 0
    led.served(0, 7)
    led.served(0, 8)
    assert led.answered(0, 8, late=False, sent=0) == 1
    assert (int(led.lost_commands[0]), int(led.lost_observations[0])) == (2, 3)


def test_a_restarted_process_counts_its_commands_again():
    """The first process received steps 0-2 and only its third command arrived (2 commands lost);
    restarted, the new one never got step 3, got step 4 (its command 1, lost) and step 5 (its
    command 2, arrived): 1 command and 1 observation lost more."""
    led = AnswerLedger(1)
    for step in range(3):
        led.served(0, step)
    assert led.answered(0, 2, late=False, sent=3) == 2
    assert (int(led.lost_commands[0]), int(led.lost_observations[0])) == (2, 0)
    led.forget(0)
    for step in range(3, 6):
        led.served(0, step)
    assert led.answered(0, 5, late=False, sent=2) == 2
    assert (int(led.lost_commands[0]), int(led.lost_observations[0])) == (3, 1)


def test_the_split_matches_the_binomial_model_on_a_simulated_lossy_round_trip():
    """Monte Carlo through the ledger: each observation is dropped on the simulator's output or
    the agent's input (probability p each); an agent that keeps up answers every one it gets,
    counting its commands; each command is dropped on the agent's output or the simulator's input.
    The ledger's split is the benchmark's expectation (`expected_lost_split`) within 4 sigma."""
    import numpy as np

    from ltl_coord_cli.bench.multihost import expected_lost_split

    rng = np.random.default_rng(11)
    n = 100_000
    for percent in (5.0, 20.0):
        p = percent / 100.0
        led = AnswerLedger(1)
        obs_in = ~(rng.random((n, 2)) < p).any(axis=1)
        cmd_in = ~(rng.random((n, 2)) < p).any(axis=1)
        sent = 0
        for step in range(n):
            led.served(0, step)
            if obs_in[step]:
                sent += 1
                if cmd_in[step]:
                    led.answered(0, step, late=False, sent=sent)
        served = n - led.open(0)
        q_obs, q_cmd = expected_lost_split(percent)
        for got, want in ((led.lost_observations[0] / served, q_obs), (led.lost_commands[0] / served, q_cmd)):
            sigma = (want * (1 - want) / served) ** 0.5
            assert abs(got - want) < 4 * sigma, (percent, got, want)
