"""The main tether's spool at its tension limit (issue 19, item 5): it pays out or holds, never
reels in, never below the winch's minimum length, and its slip work is never negative."""
import numpy as np
import pytest

from tethernet_ros.physics.tether import (
    BRAKE,
    N_TETHER_PARAMS,
    N_TETHER_STATE,
    P_BRAKE,
    P_DAMPING,
    P_EA,
    P_LIMIT,
    P_MIN,
    P_SETPOINT,
    P_SPEED,
    S_BRAKE_WORK,
    S_MODE,
    S_PAID,
    S_SLIP_WORK,
    S_TENSION,
    S_WINCH_WORK,
    WINCH,
    _spool,
)

EA = 187.0  # N: the default 2 mm main tether (59.5 MPa)


def spool(paid, mode=WINCH, *, limit=30.0, setpoint=10.0, speed=3.0, min_length=20.0,
          damping=0.0, brake=0.5):
    state = np.zeros(N_TETHER_STATE)
    state[S_PAID], state[S_MODE] = paid, mode
    params = np.zeros(N_TETHER_PARAMS)
    params[[P_EA, P_BRAKE, P_LIMIT, P_SPEED, P_MIN, P_DAMPING, P_SETPOINT]] = (
        EA, brake, limit, speed, min_length, damping, setpoint)
    return state, params


@pytest.mark.parametrize('mode', [WINCH, BRAKE])
def test_damping_past_the_limit_holds_the_spool_it_never_reels_in(mode):
    """Elastic part 1.89 N, damping 100 N, limit 30 N (brake 5 N): the old slip branch set
    the length to where the elastic part alone is the limit, 0.32 m shorter; now it holds."""
    state, params = spool(43.0, mode, damping=100.0, brake=5.0)
    d = 43.0 * (1 + 1.89 / EA)
    t = _spool(state, params, d, 1.0, 0.01)
    limit = params[P_LIMIT] if mode == WINCH else params[P_BRAKE]
    assert t == state[S_TENSION] == limit
    assert state[S_PAID] == 43.0
    assert state[S_SLIP_WORK] == state[S_BRAKE_WORK] == state[S_WINCH_WORK] == 0.0


def test_elastic_tension_past_the_limit_pays_out_to_the_limit_with_positive_work():
    state, params = spool(40.0)
    d = 44.0  # elastic tension EA 4 / 40 = 18.7 N; limit 10 N
    params[P_LIMIT] = 10.0
    t = _spool(state, params, d, 0.0, 0.01)
    paid = d * EA / (EA + 10.0)
    assert t == 10.0
    assert state[S_PAID] == pytest.approx(paid, rel=1e-14)
    assert state[S_SLIP_WORK] == pytest.approx(10.0 * (paid - 40.0) * (1 + 5.0 / EA), rel=1e-12)
    assert state[S_SLIP_WORK] > 0.0


def test_the_winch_stops_reeling_in_at_its_minimum_length():
    """Taut below the setpoint, 5 mm above the minimum: the winch (5 N of 10 N: half speed,
    1.5 cm per 10 ms) reels the last 5 mm in and books their work, T ds (1 + eps), then holds
    at the minimum, still taut below the setpoint, and books nothing more. (On a slack line
    T = 0 and the work is zero whatever the winch does; taut, a winch that went on reeling
    in, or that booked the reel-in it was asked for rather than the one it made, books more.)"""
    state, params = spool(20.005, speed=3.0)
    eps = 5.0 / EA
    d = 20.005 * (1 + eps)  # elastic tension 5 N
    assert _spool(state, params, d, 0.0, 0.01) == pytest.approx(5.0, rel=1e-12)
    assert state[S_PAID] == 20.0
    work = state[S_WINCH_WORK]
    # rel: 20.005 - 20 in floating point (4e-15 m of 5 mm)
    assert work == pytest.approx(5.0 * 0.005 * (1 + eps), rel=1e-11)
    assert 0.0 < _spool(state, params, d, 0.0, 0.01) < params[P_SETPOINT]  # 5.05 N: reel in
    assert state[S_PAID] == 20.0 and state[S_WINCH_WORK] == work


def test_a_tether_shorter_than_the_minimum_is_held_not_paid_out_to_it():
    state, params = spool(5.0)  # the brake handed over with 5 m out, minimum 20 m
    _spool(state, params, 4.0, 0.0, 0.01)
    assert state[S_PAID] == 5.0


def test_driven_past_the_limit_the_spool_never_reels_in_and_books_its_slip_work():
    """The issue's run, constructed: a 500 kg chaser thrusting away from a 1500 kg body 43 m
    out, setpoint raised to the limit, a stiff dashpot (the 0.1 m/s opening alone gives 40 N,
    past the 30 N limit). The thrust is 60 N, not the issue's 20 N, whose share on the line,
    20 x 1500 / 2000 = 15 N, is below the limit (the spool only holds there, then reels in);
    60 N gives 45 N: the spool must slip. At the limit it first holds (the damping carries
    the tension past it), then pays out, never reels in; the length stays above the minimum
    and the slip work grows by T ds (1 + T / 2 EA) for every metre paid out."""
    state, params = spool(43.0, limit=30.0, setpoint=30.0, damping=400.0)
    m_c, m_t, dt = 500.0, 1500.0, 0.01
    x_c, v_c, x_t, v_t = 0.0, -0.05, 43.0, 0.05
    paid_prev, work_prev, work = 43.0, 0.0, 0.0
    held = paid_out = 0  # steps at the limit
    for _ in range(20000):
        d = x_t - x_c
        t = _spool(state, params, d, v_t - v_c, dt)
        assert t <= params[P_LIMIT]
        if t == params[P_LIMIT]:
            assert state[S_PAID] >= paid_prev
            held += state[S_PAID] == paid_prev
            paid_out += state[S_PAID] > paid_prev
            work += t * (state[S_PAID] - paid_prev) * (1 + 0.5 * t / EA)
        assert state[S_PAID] >= params[P_MIN]
        assert state[S_SLIP_WORK] >= work_prev >= 0.0
        paid_prev, work_prev = state[S_PAID], state[S_SLIP_WORK]
        v_c += dt * (t - 60.0) / m_c
        v_t -= dt * t / m_t
        x_c += dt * v_c
        x_t += dt * v_t
    assert held > 0 and paid_out > 0  # 1617 steps held, then 18382 paying out
    assert state[S_SLIP_WORK] == pytest.approx(work, rel=1e-9) and work > 0.0  # rel: 2e4 sums
    assert x_t - x_c > params[P_MIN]
