"""The node's real-time pacing, fed with made-up wall-clock readings (no DDS, no clock)."""
import pytest

from tethernet_ros.ros.pacer import MAX_TICK_SIM_S, TICK_WALL_S, Pacer, RateSchedule

DT, PERIOD = 1e-3, 0.01


def test_real_time_owes_the_wall_time_since_the_last_tick_in_whole_steps():
    p = Pacer()
    assert p.steps(100.0, 1.0, PERIOD, DT) == 10  # first tick: one period
    p.took(100.0, 10, 0.002, 0.010, 1.0, PERIOD, DT)
    assert p.steps(100.0155, 1.0, PERIOD, DT) == 15
    p.took(100.0155, 15, 0.002, 0.025, 1.0, PERIOD, DT)
    assert p.carry_s == pytest.approx(0.0005)  # the half step is carried over
    assert p.steps(100.0260, 2.0, PERIOD, DT) == 21  # factor 2: twice the wall time
    assert p.overruns == 0


def test_a_stalled_tick_never_jumps_more_than_the_cap():
    p = Pacer()
    p.steps(0.0, 1.0, PERIOD, DT)
    p.took(0.0, 10, 0.001, 0.01, 1.0, PERIOD, DT)
    assert p.steps(5.0, 1.0, PERIOD, DT) == round(MAX_TICK_SIM_S / DT)


def test_a_tick_cut_short_leaves_its_steps_to_the_next_never_more_than_the_cap():
    """A tick steps for at most TICK_WALL_S of wall time (ros/stepping.py): the steps it did
    not take are owed to the next tick, and a solver slower than real time is owed at
    most MAX_TICK_SIM_S, not an ever-growing debt."""
    p = Pacer()
    assert p.steps(0.0, 1.0, PERIOD, DT) == 10
    p.took(0.0, 4, 1.02 * PERIOD, 0.004, 1.0, PERIOD, DT)  # cut short: 4 of its 10 steps
    assert p.steps(0.01, 1.0, PERIOD, DT) == 16
    owed = []
    for k in range(1, 200):  # one step a tick: a tenth of real time
        p.took(0.01 * k, 1, 1.02 * PERIOD, 0.004 + 0.001 * k, 1.0, PERIOD, DT)
        owed.append(p.steps(0.01 * (k + 1), 1.0, PERIOD, DT))
    assert max(owed) == round(MAX_TICK_SIM_S / DT) == owed[-1]
    assert p.overruns == 200


def test_restart_owes_one_period_not_the_pause():
    p = Pacer()
    p.steps(0.0, 1.0, PERIOD, DT)
    p.took(0.0, 10, 0.001, 0.01, 1.0, PERIOD, DT)
    p.restart()
    assert p.steps(60.0, 1.0, PERIOD, DT) == 10


def test_as_fast_as_possible_is_recorded_but_never_an_overrun():
    """At factor 0 the node steps for TICK_WALL_S a tick; the pacer keeps the step time and
    the achieved factor, and counts no overrun however long a tick took."""
    p = Pacer()
    p.took(0.0, 800, TICK_WALL_S, 0.8, 0.0, PERIOD, DT)
    p.took(0.01, 1600, 0.5, 2.4, 0.0, PERIOD, DT)  # far over the tick
    assert p.overruns == 0
    assert p.step_wall_s == 0.5 / 1600
    assert p.achieved() == pytest.approx((2.4 - 0.8) / 0.01)


def test_overruns_and_the_achieved_factor_window():
    p = Pacer()
    assert p.achieved() == 0.0
    sim = 0.0
    for k in range(60):  # 0.1 s ticks: 3 s at half real time, then 3 s at real time
        now = 0.1 * k
        n = p.steps(now, 1.0, PERIOD, DT)
        sim += 0.05 if k < 30 else 0.1
        p.took(now, n, 0.02 if k >= 58 else 0.001, sim, 1.0, PERIOD, DT)
    assert p.overruns == 2  # ticks whose stepping took longer than the period
    assert p.achieved() == pytest.approx(1.0)  # only the last WINDOW_S counts


def _ticks(rate_hz: float, seconds: float, jitter: float, seed: int = 0):
    """Tick times at `rate_hz`, each off its slot by up to +-jitter of a period (seeded)."""
    import random
    rng = random.Random(seed)
    period = 1.0 / rate_hz
    return [100.0 + k * period + rng.uniform(-jitter, jitter) * period
            for k in range(int(seconds * rate_hz))]


@pytest.mark.parametrize('jitter', [0.1, 0.3, 0.4])
def test_topics_go_out_at_their_rates_on_a_jittery_timer(jitter):
    s = RateSchedule()
    ticks = _ticks(100.0, 10.0, jitter)
    sent = {name: sum(s.due(name, rate, t, PERIOD) for t in ticks)
            for name, rate in (('blocks', 100.0), ('markers', 30.0), ('diagnostics', 2.0))}
    assert sent['blocks'] == len(ticks)  # a topic at the timer's rate: every tick
    assert abs(sent['markers'] - 300) <= 1
    assert abs(sent['diagnostics'] - 20) <= 1


def test_a_stalled_timer_does_not_burst_and_out_of_turn_restarts_the_slots():
    s = RateSchedule()
    assert s.due('m', 30.0, 0.0, PERIOD)
    assert not s.due('m', 30.0, 0.01, PERIOD)
    assert s.due('m', 30.0, 5.0, PERIOD)           # after a 5 s stall: once,
    assert not s.due('m', 30.0, 5.01, PERIOD)      # not the 150 slots it missed
    assert s.due('m', 30.0, 5.03, PERIOD)          # then on its slots, a tick early at most
    s.sent('m', 30.0, 5.05)                        # forced out of turn
    assert not s.due('m', 30.0, 5.07, PERIOD)
    assert s.due('m', 30.0, 5.05 + 1 / 30, PERIOD)
