"""The drive's imperfections against closed forms (docs/design.md, *The device model*).

References are the analytic solutions of Eq 8 (``T dv/dt = -v + K (u + d)``)
written out here, never the core's own closed forms.
"""

import math
from pathlib import Path
import types

import numpy as np
import pytest

from chisel_common.params import ParameterError, resolve_parameters
from chisel_drive_sim.drive import Drive, DriveImperfections
from chisel_drive_sim.parameters import DRIVE_PARAMETERS, make_drive, reads_force

T_M = np.array([0.00493, 0.00491, 0.00576])  # paper Eq 8
DT = 0.001
# The ideal drive is this commit's core, unchanged (read from git by the test).
REFERENCE_COMMIT = '8364623'
DRIVE_PATH = 'src/chisel_drive_sim/chisel_drive_sim/drive.py'


def make(gain=(1.0, 1.0, 1.0), **imperfections):
    return Drive(T_M, list(gain), DT, 0.76, -10.0, 10.0, 0.0,
                 imperfections=DriveImperfections(**imperfections))


def shifted_held_response(inputs, t, delay, tm, km):
    """Eq 8 from rest at ``t``, ``inputs[j]`` held on ``[j dt + delay, (j+1) dt + delay)``.

    Superposition of shifted analytic steps: ``v = K sum_j du_j (1 - exp(-s_j / T))``,
    ``x = K sum_j du_j (s_j - T (1 - exp(-s_j / T)))``, ``s_j = max(t - j dt - delay, 0)``.
    """
    jumps = np.diff(np.asarray(inputs, float), prepend=0.0)
    s = np.maximum(np.asarray(t)[:, None] - np.arange(len(jumps))[None, :] * DT - delay, 0.0)
    g = -np.expm1(-s / tm)
    return km * (s - tm * g) @ jumps, km * g @ jumps


def run(drive, commands, **kw):
    pos, vel = [], []
    for u in commands:
        pos.append(drive.position)
        vel.append(drive.velocity)
        drive.step(u, **kw)
    return np.array(pos), np.array(vel)


# ------------------------------------------------------------------ delays
@pytest.mark.parametrize('delay', [0.002, 0.00137, 0.0004, 0.005])
def test_a_command_step_appears_shifted_by_exactly_the_command_delay(delay):
    n = 30
    pos, vel = run(make(gain=(1.0, 0.8, 1.2), command_delay_s=delay), [[0.3] * 3] * n)
    t = np.arange(n) * DT
    for i, km in enumerate((1.0, 0.8, 1.2)):
        s = np.maximum(t - delay, 0.0)
        v = 0.3 * km * -np.expm1(-s / T_M[i])
        x = 0.3 * km * (s + T_M[i] * np.expm1(-s / T_M[i]))
        np.testing.assert_allclose(vel[:, i], v, rtol=0, atol=1e-12 * abs(v).max())
        np.testing.assert_allclose(pos[:, i], x, rtol=0, atol=1e-12 * abs(x).max())
    assert np.all(vel[t <= delay + 1e-15] == 0.0)


@pytest.mark.parametrize('delay', [0.00063, 0.0023])
def test_held_commands_act_shifted_by_the_command_delay(delay):
    n = 80
    u = 0.2 * np.sin(2 * np.pi * 15.0 * np.arange(n) * DT) + 0.05
    pos, vel = run(make(command_delay_s=delay), [[ui] * 3 for ui in u])
    t = np.arange(n) * DT
    for i in range(3):
        x, v = shifted_held_response(u, t, delay, T_M[i], 1.0)
        np.testing.assert_allclose(vel[:, i], v, rtol=0, atol=1e-12 * abs(v).max())
        np.testing.assert_allclose(pos[:, i], x, rtol=0, atol=1e-12 * abs(x).max())


@pytest.mark.parametrize('delay', [0.00063, 0.0023, 0.005])
def test_the_reported_state_is_the_analytic_state_at_t_minus_the_measurement_delay(delay):
    n = 80
    u = 0.2 * np.sin(2 * np.pi * 15.0 * np.arange(n) * DT) + 0.05
    drive = make(measurement_delay_s=delay)
    pos, vel = run(drive, [[ui] * 3 for ui in u])
    t = np.arange(n) * DT
    for i in range(3):
        # At t - delay the state is that of the undelayed drive there (rest before 0).
        x, v = shifted_held_response(u, t - delay, 0.0, T_M[i], 1.0)
        np.testing.assert_allclose(vel[:, i], v, rtol=0, atol=1e-12 * abs(v).max())
        np.testing.assert_allclose(pos[:, i], x, rtol=0, atol=1e-12 * abs(x).max())
    # The carriage itself is not delayed.
    x_now, v_now = shifted_held_response(u, [n * DT], 0.0, T_M[0], 1.0)
    assert drive.true_velocity[0] == pytest.approx(v_now[0], rel=1e-12)
    assert drive.true_position[0] == pytest.approx(x_now[0], rel=1e-12)


def test_command_and_measurement_delays_add_up():
    n = 40
    u = np.where(np.arange(n) < 20, 0.3, -0.1)
    pos, vel = run(make(command_delay_s=0.0012, measurement_delay_s=0.0021),
                   [[ui] * 3 for ui in u])
    x, v = shifted_held_response(u, np.arange(n) * DT, 0.0033, T_M[1], 1.0)
    np.testing.assert_allclose(vel[:, 1], v, rtol=0, atol=1e-12 * abs(v).max())
    np.testing.assert_allclose(pos[:, 1], x, rtol=0, atol=1e-12 * abs(x).max())


def test_realtime_spans_give_the_same_delayed_trajectory_as_periods():
    # The node advances to each command's arrival, then to the next tick: the
    # pieces compose (no friction here, whose d is sampled per span).
    periods = make(command_delay_s=0.00137, measurement_delay_s=0.0008)
    spans = make(command_delay_s=0.00137, measurement_delay_s=0.0008)
    for k in range(60):
        u = [0.3 * math.sin(0.2 * k)] * 3
        periods.step(u)
        spans.advance(u, 0.00041)
        spans.advance(u, DT - 0.00041)
    np.testing.assert_allclose(spans.position, periods.position, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(spans.velocity, periods.velocity, rtol=1e-12, atol=1e-15)


# ------------------------------------------------------------------ friction
@pytest.mark.parametrize('u', [0.3, -0.2])
def test_coulomb_friction_costs_k_m_times_its_level_at_steady_state(u):
    km, coulomb = (1.0, 0.8, 1.2), 0.02
    drive = make(gain=km, coulomb_m_s=coulomb, coulomb_smoothing_m_s=5e-3)
    run(drive, [[u] * 3] * 300)  # 300 ms: 52 time constants; |v| >= 0.14 m/s = 28 v_s
    deficit = np.array(km) * abs(u) - np.abs(drive.velocity)
    np.testing.assert_allclose(deficit, np.array(km) * coulomb, rtol=1e-12)
    # Smooth through zero: at rest without a command it stays at rest.
    still = make(coulomb_m_s=coulomb)
    run(still, [[0.0] * 3] * 10)
    assert still.velocity.tolist() == [0.0, 0.0, 0.0]


def test_viscous_friction_gives_k_u_over_one_plus_k_b():
    # T v' = -v + K (u - b v) is at rest in v when v = K u / (1 + K b).
    km, b, u = np.array([1.0, 0.8, 1.2]), 0.25, 0.3
    drive = make(gain=km, viscous=b)
    run(drive, [[u] * 3] * 300)
    np.testing.assert_allclose(drive.velocity, km * u / (1.0 + km * b), rtol=1e-12)


@pytest.mark.parametrize('x0', [0.00125, -0.0031, 0.0007])
@pytest.mark.parametrize('v0', [0.2, -0.15])
def test_screw_ripple_varies_the_coulomb_level_along_the_lead(x0, v0):
    coulomb, amplitude, period, smoothing, u = 0.005, 0.004, 0.005, 5e-3, 0.1
    drive = make(coulomb_m_s=coulomb, ripple_m_s=amplitude, ripple_period_m=period,
                 coulomb_smoothing_m_s=smoothing)
    drive.position, drive.velocity = [x0] * 3, [v0] * 3
    drive.step([u] * 3)
    # d = -(C + A sin(2 pi x0 / p)) tanh(v0 / v_s), held one period from (x0, v0):
    # v = K w + (v0 - K w) e, x = x0 + K w dt + (v0 - K w) T (1 - e), w = u + d, K = 1.
    d = -(coulomb + amplitude * math.sin(2 * math.pi * x0 / period)) * math.tanh(v0 / smoothing)
    w, e = u + d, np.exp(-DT / T_M)
    np.testing.assert_allclose(drive.velocity, w + (v0 - w) * e, rtol=1e-12)
    np.testing.assert_allclose(drive.position, x0 + w * DT + (v0 - w) * T_M * (1 - e),
                               rtol=1e-12)
    if x0 == 0.00125:  # a quarter lead: the level is C + A
        assert math.sin(2 * math.pi * x0 / period) == pytest.approx(1.0, rel=1e-15)


def test_screw_ripple_does_not_move_a_drive_at_rest():
    # Friction, however it varies along the lead, cannot push a carriage at rest.
    drive = make(coulomb_m_s=0.004, ripple_m_s=0.004, ripple_period_m=0.005)
    drive.position = [0.00125, -0.0031, 0.0007]
    run(drive, [[0.0] * 3] * 20)
    assert drive.velocity.tolist() == [0.0, 0.0, 0.0]
    assert drive.position.tolist() == [0.00125, -0.0031, 0.0007]


def test_a_ripple_above_the_coulomb_level_is_refused_naming_both():
    with pytest.raises(ValueError, match=r'ripple_m_s .* must be <= coulomb_m_s'):
        make(coulomb_m_s=(0.001, 0.001, 0.001), ripple_m_s=(0.0, 0.002, 0.0))


def test_servo_compliance_offsets_the_velocity_by_c_f():
    c, force, u = 2e-4, np.array([10.0, -25.0, 40.0]), 0.1
    drive = make(gain=(1.0, 0.8, 1.2), compliance_m_s_per_n=c)
    run(drive, [[u] * 3] * 300, force_n=force)
    km = np.array([1.0, 0.8, 1.2])
    np.testing.assert_allclose(drive.velocity - km * u, km * c * force, rtol=1e-12)
    ideal = make(gain=(1.0, 0.8, 1.2))
    run(ideal, [[u] * 3] * 300, force_n=force)  # no compliance: the force does nothing
    np.testing.assert_allclose(ideal.velocity, km * u, rtol=1e-12)


def test_a_friction_the_sampled_drive_cannot_hold_is_rejected():
    with pytest.raises(ValueError, match='friction on axis 0'):
        make(coulomb_m_s=0.05, coulomb_smoothing_m_s=1e-3)  # slope 50, the bound 9.9


# ------------------------------------------------------------------ encoder
def test_the_encoder_reports_multiples_and_the_backward_difference():
    r = 1e-6
    n = 200
    u = 0.2 * np.sin(2 * np.pi * 5.0 * np.arange(n) * DT)
    drive = make(encoder_resolution_m=[r, r, 0.0])
    pos, vel, true = [], [], []
    for ui in u:
        pos.append(drive.position)
        vel.append(drive.velocity)
        true.append(drive.true_position)
        drive.step([ui] * 3)
    pos, vel, true = np.array(pos), np.array(vel), np.array(true)
    counts = pos[:, :2] / r
    np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)
    assert np.all(np.abs(pos[:, :2] - true[:, :2]) <= r / 2 * (1 + 1e-9))
    assert len(np.unique(pos[:, 0])) > 50  # it moved through many increments
    backward = np.diff(pos[:, :2], axis=0, prepend=pos[:1, :2]) / DT
    np.testing.assert_allclose(vel[:, :2], backward, rtol=0, atol=1e-9)
    # The axis without an encoder resolution reports the exact state.
    x, v = shifted_held_response(u, np.arange(n) * DT, 0.0, T_M[2], 1.0)
    np.testing.assert_allclose(pos[:, 2], x, rtol=0, atol=1e-12 * abs(x).max())
    np.testing.assert_allclose(vel[:, 2], v, rtol=0, atol=1e-12 * abs(v).max())


# ------------------------------------------------------------------ current limit
def test_the_acceleration_limit_is_never_exceeded_and_the_ramp_is_exact():
    a_max, u = 40.0, 0.76
    drive = make(acceleration_limit_m_s2=a_max)
    n = 60
    pos, vel = run(drive, [[u] * 3] * n)
    assert np.all(np.abs(np.diff(vel, axis=0)) <= a_max * DT * (1 + 1e-12))
    # Ramp at a_max until K u - v = a_max T, then Eq 8's exponential.
    t = np.arange(n) * DT
    for i in range(3):
        t_1 = (u - a_max * T_M[i]) / a_max
        v = np.where(t <= t_1, a_max * t, u - a_max * T_M[i] * np.exp(-(t - t_1) / T_M[i]))
        np.testing.assert_allclose(vel[:, i], v, rtol=1e-12, atol=1e-15)
    fine = make(acceleration_limit_m_s2=a_max)
    v_prev = 0.0
    for _ in range(400):  # sampled at 0.1 ms, across a reversal too
        fine.advance([u if _ < 200 else -u] * 3, 1e-4)
        assert abs(fine.velocity[1] - v_prev) <= a_max * 1e-4 * (1 + 1e-12)
        v_prev = fine.velocity[1]


# ------------------------------------------------------------------ parameters
def params(**values):
    return resolve_parameters(DRIVE_PARAMETERS, values)


@pytest.mark.parametrize('value', [-0.001, 0.006])
def test_a_bad_delay_is_rejected_naming_the_parameter(value):
    for name in ('delay.command_s', 'delay.measurement_s'):
        with pytest.raises(ParameterError, match=f"parameter '{name}'") as err:
            params(**{name: value})
        assert '\n' not in str(err.value)


def test_the_drive_reads_the_force_only_where_an_axis_it_has_is_compliant():
    assert not reads_force(params(axes=5))
    assert reads_force(params(axes=3, servo_compliance_m_s_per_n=(0.0, 2e-5, 0.0)))
    rotation = {'rotation.servo_compliance_rad_s_per_nm': (0.01, 0.0)}
    assert reads_force(params(axes=5, **rotation))
    assert not reads_force(params(axes=3, **rotation))   # three axes have no rotation


def test_negative_resolutions_and_frictions_are_rejected():
    for name, value in [('encoder.resolution_m', -1e-6), ('encoder.resolution_rad', -1e-4),
                        ('friction.coulomb_m_s', (0.0, -0.01, 0.0)),
                        ('acceleration_limit_m_s2', (-1.0, 0.0, 0.0))]:
        with pytest.raises(ParameterError, match=f"parameter '{name}'"):
            params(**{name: value})


def test_make_drive_refuses_a_ripple_above_the_coulomb_level_naming_the_parameter():
    with pytest.raises(ParameterError, match=r'friction\.ripple_m_s.*friction\.coulomb_m_s'):
        make_drive(params(**{'friction.ripple_m_s': (0.001, 0.0, 0.0)}))


def test_make_drive_hands_every_imperfection_to_the_drive_axis_by_axis():
    values = params(axes=5, **{
        'delay.command_s': 0.0013, 'delay.measurement_s': 0.0004,
        'friction.coulomb_m_s': (0.01, 0.02, 0.03), 'friction.viscous': (0.1, 0.2, 0.3),
        'friction.ripple_m_s': (0.001, 0.0, 0.0), 'friction.ripple_period_m': (0.004,) * 3,
        'servo_compliance_m_s_per_n': (1e-4, 2e-4, 3e-4), 'encoder.resolution_m': 1e-6,
        'encoder.resolution_rad': 1e-4, 'acceleration_limit_m_s2': (50.0, 60.0, 70.0),
        'rotation.friction.coulomb_rad_s': (0.1, 0.2), 'rotation.friction.viscous': (0.4, 0.5),
        'rotation.servo_compliance_rad_s_per_nm': (0.01, 0.02),
        'rotation.acceleration_limit_rad_s2': (500.0, 600.0)})
    imp = make_drive(values).imperfections.per_axis(5)
    assert imp['command_delay_s'] == [0.0013] * 5
    assert imp['measurement_delay_s'] == [0.0004] * 5
    assert imp['coulomb_m_s'] == [0.01, 0.02, 0.03, 0.1, 0.2]
    assert imp['coulomb_smoothing_m_s'] == [0.005] * 3 + [0.05] * 2
    assert imp['viscous'] == [0.1, 0.2, 0.3, 0.4, 0.5]
    assert imp['ripple_m_s'] == [0.001, 0.0, 0.0, 0.0, 0.0]
    assert imp['ripple_period_m'][:3] == [0.004] * 3
    assert imp['compliance_m_s_per_n'] == [1e-4, 2e-4, 3e-4, 0.01, 0.02]
    assert imp['encoder_resolution_m'] == [1e-6] * 3 + [1e-4] * 2
    assert imp['acceleration_limit_m_s2'] == [50.0, 60.0, 70.0, 500.0, 600.0]
    three = make_drive(dict(values, axes=3)).imperfections.per_axis(3)
    assert three['coulomb_m_s'] == [0.01, 0.02, 0.03]
    assert make_drive(params()).imperfections.is_ideal()


# ------------------------------------------------------------------ the ideal drive
def old_core():
    """The drive core before the imperfections (commit 8364623), as a module.

    Frozen in ``data/reference_drive.py.txt`` (``git show 8364623:...drive.py``), so
    the comparison runs wherever the tests do, with or without the git history.
    """
    path = Path(__file__).resolve().parent / 'data' / 'reference_drive.py.txt'
    module = types.ModuleType('reference_drive')
    exec(compile(path.read_text(), f'{REFERENCE_COMMIT}:{DRIVE_PATH}', 'exec'), module.__dict__)
    return module


def exercise(drive, n_axes, seed=3):
    """Every output of a drive over a run that saturates, stops, gets NaNs and spans."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(1500):
        u = 0.9 * np.sin(0.013 * k + np.arange(n_axes)) + 0.3 \
            + 0.05 * rng.standard_normal(n_axes)
        if k % 97 == 0:
            u[k % n_axes] = np.nan
        d = 0.01 * rng.standard_normal(n_axes)
        if k % 5 == 4:  # realtime: a command arriving mid-period
            span = float(rng.uniform(0.0, DT))
            results = [drive.advance(u, span, d), drive.advance(u * 0.5, DT - span)]
        else:
            results = [drive.step(u, d)]
        for r in results:
            out.append(('step', r.applied_command, r.saturated, r.at_stop, r.rejected))
        out.append(('state', drive.position, drive.velocity, *drive.state))
    return out


@pytest.mark.parametrize('axes', [3, 5])
def test_with_every_imperfection_off_the_drive_is_the_old_core_bit_for_bit(axes):
    values = params(axes=axes)
    reference = make_drive(values)  # to get the exact constructor arguments
    args = (reference.time_constant_s, reference.gain, reference.dt_s,
            reference.velocity_limit, reference.travel_min_m, reference.travel_max_m,
            reference.initial_position_m)
    old = old_core().Drive(*args)
    expected = exercise(old, axes)
    steps = [row for row in expected if row[0] == 'step']
    # The run reaches every branch: saturation, a hard stop, a NaN command.
    assert any(np.any(r[2]) for r in steps) and any(np.any(r[3]) for r in steps)
    assert any(r[4] for r in steps)
    for drive in (make_drive(values), Drive(*args, imperfections=DriveImperfections())):
        got = exercise(drive, axes)
        assert len(got) == len(expected)
        for a, b in zip(got, expected):
            for x, y in zip(a, b):
                assert np.array_equal(np.asarray(x), np.asarray(y))
    # The comparison sees a difference as small as a 0.1 ms delay.
    delayed = Drive(*args, imperfections=DriveImperfections(command_delay_s=1e-4))
    got = exercise(delayed, axes)
    assert not all(np.array_equal(np.asarray(x), np.asarray(y))
                   for a, b in zip(got, expected) for x, y in zip(a, b))
