import numpy as np
import pytest

from chisel_common.testing import held_input_response
from chisel_drive_sim.drive import Drive

T_M = np.array([0.00493, 0.00491, 0.00576])  # paper Eq 8
DT = 0.001


def make(**kw):
    args = dict(time_constant_s=T_M, gain=[1.0, 1.0, 1.0], dt_s=DT, velocity_limit=0.76,
                travel_min_m=-10.0, travel_max_m=10.0, initial_position_m=0.0)
    args.update(kw)
    return Drive(**args)


def run(drive, commands):
    pos, vel = [], []
    for u in commands:
        pos.append(drive.position.copy())
        vel.append(drive.velocity.copy())
        drive.step(u)
    return np.array(pos), np.array(vel)


def step_position(t, tm, km):
    return km * (t + tm * np.expm1(-t / tm))


def step_velocity(t, tm, km):
    return -km * np.expm1(-t / tm)


def test_step_response_matches_eq8_solution():
    drive = make(gain=[1.0, 0.8, 1.2])
    km = np.array([1.0, 0.8, 1.2])
    n = 200
    pos, vel = run(drive, [np.full(3, 0.3)] * n)
    t = np.arange(n) * DT
    for i in range(3):
        x = 0.3 * step_position(t, T_M[i], km[i])
        v = 0.3 * step_velocity(t, T_M[i], km[i])
        np.testing.assert_allclose(pos[:, i], x, rtol=1e-9, atol=1e-9 * np.abs(x).max())
        np.testing.assert_allclose(vel[:, i], v, rtol=1e-9, atol=1e-9 * np.abs(v).max())


def test_held_sine_response_matches_continuous_solution_in_steady_state():
    n = 600
    t = np.arange(n) * DT
    u = 0.2 * np.sin(2 * np.pi * 15.0 * t)
    drive = make()
    pos, vel = run(drive, [np.full(3, ui) for ui in u])
    for i in range(3):
        x = held_input_response(lambda s: step_position(s, T_M[i], 1.0), u, DT)
        v = held_input_response(lambda s: step_velocity(s, T_M[i], 1.0), u, DT)
        late = slice(n // 2, n)
        np.testing.assert_allclose(pos[late, i], x[late], rtol=0,
                                   atol=1e-9 * np.abs(x[late]).max())
        np.testing.assert_allclose(vel[late, i], v[late], rtol=0,
                                   atol=1e-9 * np.abs(v[late]).max())


def test_command_saturates_at_velocity_limit():
    drive = make()
    for _ in range(200):
        result = drive.step([5.0, -5.0, 0.1])
    assert result.saturated.tolist() == [True, True, False]
    np.testing.assert_allclose(drive.velocity, [0.76, -0.76, 0.1], rtol=1e-9)


def test_hard_stop_holds_position_and_kills_velocity_into_it():
    drive = make(travel_min_m=-0.145, travel_max_m=0.145, initial_position_m=0.14)
    hits = [drive.step([0.5, 0.5, -0.5]).at_stop for _ in range(100)]
    assert drive.position[0] == 0.145 and drive.velocity[0] == 0.0
    assert any(h[0] for h in hits)
    assert drive.position[2] < 0.14  # the other direction is free


def test_nan_command_is_replaced_by_zero_and_reported():
    drive = make()
    drive.step([0.1, 0.1, 0.1])
    result = drive.step([np.nan, np.inf, 0.1])
    assert result.rejected
    assert np.all(np.isfinite(drive.position)) and np.all(np.isfinite(drive.velocity))
    assert result.applied_command.tolist() == [0.0, 0.0, 0.1]


def test_stops_on_its_own_with_zero_command():
    drive = make()
    for _ in range(50):
        drive.step([0.5, 0.5, 0.5])
    for _ in range(200):  # 200 ms > 34 time constants
        drive.step([0.0, 0.0, 0.0])
    np.testing.assert_allclose(drive.velocity, 0.0, atol=1e-12)


@pytest.mark.parametrize('kw, message', [
    (dict(time_constant_s=[0.0, 0.1, 0.1]), 'time_constant_s'),
    (dict(gain=[1.0, -1.0, 1.0]), 'gain'),
    (dict(dt_s=0.0), 'dt_s'),
    (dict(velocity_limit=0.0), 'velocity_limit'),
    (dict(travel_min_m=1.0, travel_max_m=0.5), 'travel_min_m'),
    (dict(initial_position_m=20.0), 'initial_position_m'),
])
def test_constructor_names_the_bad_argument(kw, message):
    with pytest.raises(ValueError, match=message):
        make(**kw)


def test_advance_over_any_span_matches_the_eq8_solution():
    # A command applied the moment it arrives (realtime): the plant runs
    # 0.37 ms on the old command, then the rest on the new one.
    drive = make()
    tau = 0.37e-3
    drive.advance(np.full(3, 0.2), tau)
    np.testing.assert_allclose(drive.velocity, 0.2 * step_velocity(tau, T_M, 1.0), rtol=1e-12)
    np.testing.assert_allclose(drive.position, 0.2 * step_position(tau, T_M, 1.0), rtol=1e-12)
    # Then a new command from that state: superposition of the two steps.
    drive.advance(np.full(3, -0.1), DT - tau)
    v = 0.2 * step_velocity(DT, T_M, 1.0) - 0.3 * step_velocity(DT - tau, T_M, 1.0)
    x = 0.2 * step_position(DT, T_M, 1.0) - 0.3 * step_position(DT - tau, T_M, 1.0)
    np.testing.assert_allclose(drive.velocity, v, rtol=1e-9)
    np.testing.assert_allclose(drive.position, x, rtol=1e-9, atol=1e-15)


def test_advance_by_one_period_is_step_and_split_periods_compose():
    a, b, c = make(), make(), make()
    for k in range(50):
        u = np.full(3, 0.3 * np.sin(0.1 * k))
        a.step(u)
        b.advance(u, DT)
        c.advance(u, 0.4e-3)
        c.advance(u, 0.6e-3)
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_allclose(c.position, a.position, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(c.velocity, a.velocity, rtol=1e-10, atol=1e-15)


def test_hold_equals_advance_to_the_bit():
    # The node's step (no report) against advance: random spans (a period
    # among them), commands beyond the limit, a NaN, and the hard stops.
    rng = np.random.default_rng(7)
    a = make(travel_min_m=-0.002, travel_max_m=0.003, velocity_limit=[0.76, 0.5, 0.3])
    b = make(travel_min_m=-0.002, travel_max_m=0.003, velocity_limit=[0.76, 0.5, 0.3])
    stops = 0
    for k in range(2000):
        u = rng.uniform(-1.0, 1.0, 3).tolist()
        if k % 97 == 0:
            u[1] = float('nan')
        span = DT if k % 5 == 0 else float(rng.uniform(0.0, 2 * DT))
        step = a.advance(u, span)
        b.hold(u, span)
        stops += int(step.at_stop.any())
        assert b._x == a._x and b._v == a._v, k
        assert [str(v) for v in b.velocity] == [str(v) for v in a.velocity], k  # zero signs
    assert stops > 100  # the stops were reached, not only free motion
    with pytest.raises(ValueError, match='duration_s'):
        b.hold([0.0] * 3, -1e-4)


def test_advance_keeps_the_limits_and_rejects_negative_spans():
    drive = make(travel_max_m=0.001)
    drive.advance([10.0, np.nan, 0.0], 0.01)
    assert drive.position[0] == 0.001 and drive.velocity[0] <= 0.0  # at the hard stop
    assert drive.position[1] == 0.0  # NaN applied as zero
    with pytest.raises(ValueError, match='duration_s'):
        drive.advance([0.0, 0.0, 0.0], -1e-3)


def test_a_velocity_limit_per_axis_limits_each_axis():
    drive = Drive([0.005] * 5, [1.0] * 5, 0.001, [0.76] * 3 + [20.61] * 2,
                  [-0.145] * 3 + [-1.134464] * 2, [0.145] * 3 + [1.134464] * 2, [0.0] * 5)
    step = drive.step([1.0, -1.0, 0.5, 30.0, -10.0])
    assert step.applied_command.tolist() == [0.76, -0.76, 0.5, 20.61, -10.0]
    assert step.saturated.tolist() == [True, True, False, True, False]
    for _ in range(2000):
        drive.step([0.0, 0.0, 0.0, 30.0, -30.0])
    # At the hard stops, never beyond.
    assert drive.position[3:].tolist() == [1.134464, -1.134464]
    with pytest.raises(ValueError, match='velocity_limit must be > 0'):
        Drive([0.005] * 2, [1.0] * 2, 0.001, [0.76, 0.0], -0.1, 0.1, 0.0)
