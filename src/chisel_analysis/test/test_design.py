"""design: margins against an independent calculation; block diagrams against the closed forms."""

import numpy as np
import pytest

from chisel_analysis.config import load_config
from chisel_analysis.design import (FEEDBACK_LAWS, check_sweep, closed_loop_velocity, loop_design,
                                    robustness, sampled_loop)
from chisel_analysis.sweep import FrequencyResponse, analytic_velocity_response

from conftest import CONFIG


@pytest.fixture(scope='module')
def config():
    # The paper's three translations (the file's default is five axes).
    return load_config(CONFIG, axes=3)


@pytest.fixture(scope='module')
def design(config):
    return loop_design(config)


def _params(config, axis='y', lead='phase_lead'):
    """``T_m, K_m, k, alpha, T`` of ``axis`` and ``lead``, and ``w_i`` of model following."""
    i = 'xyz'.index(axis)
    adm = config['admittance']
    extra = (adm['model_following.integral_per_s'],) if lead == 'model_following' else ()
    return (config['drive_sim']['time_constant_s'][i], config['drive_sim']['gain'][i],
            adm[f'{lead}.gain_per_s'], adm[f'{lead}.alpha'], adm[f'{lead}.time_constant_s'],
            *extra)


def _crossover(coefficients_in_u):
    """The one positive real root u = w^2 of a polynomial in u, as w."""
    roots = np.roots(coefficients_in_u)
    real = roots[(np.abs(roots.imag) < 1e-9 * np.abs(roots)) & (roots.real > 0)].real
    assert real.size == 1, roots
    return float(np.sqrt(real[0]))


def _lead_loop(tm, km, k, alpha, t, w_i=0.0):
    """Crossover and phase margin of K_m C / (s (T_m s + 1)) in closed form.

    ``C = k (1 + alpha T s)/(1 + T s)`` (Eq 18), ``+ k w_i / s`` with ``w_i > 0``
    (model following's integral action).
    """
    if w_i == 0.0:
        # |K_m C(jw) / (jw (T_m jw + 1))| = 1, squared, with u = w^2:
        # T_m^2 T^2 u^3 + (T_m^2 + T^2) u^2 + (1 - (K_m k alpha T)^2) u - (K_m k)^2 = 0.
        wc = _crossover([tm**2 * t**2, tm**2 + t**2, 1.0 - (km * k * alpha * t)**2,
                         -(km * k)**2])
        phase = -90.0 + np.degrees(-np.arctan(tm * wc) + np.arctan(alpha * t * wc)
                                   - np.arctan(t * wc))
        return wc, phase
    # L = K_m k N(s) / (s^2 (T_m s + 1)(T s + 1)), N = alpha T s^2 + (1 + w_i T) s + w_i.
    # |L(jw)| = 1 squared, u = w^2: T_m^2 T^2 u^4 + (T_m^2 + T^2) u^3 + u^2
    # - (K_m k)^2 (alpha^2 T^2 u^2 + ((1 + w_i T)^2 - 2 alpha T w_i) u + w_i^2) = 0.
    g2 = (km * k)**2
    wc = _crossover([tm**2 * t**2, tm**2 + t**2, 1.0 - g2 * alpha**2 * t**2,
                     -g2 * ((1.0 + w_i * t)**2 - 2.0 * alpha * t * w_i), -g2 * w_i**2])
    # The phase: arg N(jw) - 180 - atan(T_m w) - atan(T w).
    n_phase = np.arctan2((1.0 + w_i * t) * wc, w_i - alpha * t * wc**2)
    phase = np.degrees(n_phase - np.arctan(tm * wc) - np.arctan(t * wc)) - 180.0
    return wc, phase


def test_crossover_and_phase_margin_with_the_phase_lead(config, design):
    wc, phase = _lead_loop(*_params(config))
    assert design.margins.gain_crossover_rad_s == pytest.approx(wc, rel=1e-6)
    assert design.margins.phase_margin_deg == pytest.approx(180.0 + phase, abs=1e-5)
    # The paper's values: about 4.07 rad/s and 97.3 degrees.
    assert wc == pytest.approx(4.072, abs=1e-3)
    assert 180.0 + phase == pytest.approx(97.34, abs=0.01)


def test_crossover_and_phase_margin_with_the_gain_only(config, design):
    tm, km, k, _, _ = _params(config)
    # |K_m k / (jw (T_m jw + 1))| = 1:  T_m^2 u^2 + u - (K_m k)^2 = 0.
    wc = _crossover([tm**2, 1.0, -(km * k)**2])
    assert design.margins_gain_only.gain_crossover_rad_s == pytest.approx(wc, rel=1e-6)
    assert design.margins_gain_only.phase_margin_deg == pytest.approx(
        90.0 - np.degrees(np.arctan(tm * wc)), abs=1e-5)
    # The lead raises the crossover (the loop's bandwidth) and the phase margin.
    assert design.margins.gain_crossover_rad_s > 1.3 * wc
    assert design.margins.phase_margin_deg > design.margins_gain_only.phase_margin_deg


def test_gain_margin_is_infinite(config, design):
    # The phase -90 - atan(T_m w) + atan(alpha T w) - atan(T w) stays above -180
    # for every w (alpha > 1, atan(T_m w) < 90): no phase crossover.
    tm, _, _, alpha, t = _params(config)
    w = np.logspace(-3, 7, 2000)
    phase = -90.0 + np.degrees(-np.arctan(tm * w) + np.arctan(alpha * t * w) - np.arctan(t * w))
    assert np.all(phase > -180.0)
    for m in (design.margins, design.margins_gain_only):
        assert m.gain_margin == np.inf and np.isnan(m.phase_crossover_rad_s)


def test_open_loop_responses_are_the_products(config, design):
    tm, km, k, alpha, t = _params(config)
    s = 1j * design.frequencies_rad_s
    p_dx = km / (s * (tm * s + 1.0))
    c = k * (1.0 + alpha * t * s) / (1.0 + t * s)
    np.testing.assert_allclose(design.open_loop_response, p_dx * c, rtol=1e-12)
    np.testing.assert_allclose(design.open_loop_gain_only_response, p_dx * k, rtol=1e-12)
    np.testing.assert_allclose(design.phase_lead_response, c, rtol=1e-12)


@pytest.mark.parametrize('axis', ['x', 'y', 'z'])
@pytest.mark.parametrize('controller', ['conventional', 'two_dof', 'model_following'])
def test_block_diagrams_equal_the_spec_formulas(config, controller, axis):
    # control.interconnect of Fig 2 / Fig 12 against the closed forms in docs/design.md.
    w = np.logspace(-2, 3, 301)
    d = loop_design(config, axis=axis, frequencies_rad_s=w)
    expected = analytic_velocity_response(config, controller, w, axis)
    np.testing.assert_allclose(d.velocity_responses[controller].response, expected, rtol=1e-9)


def test_virtual_model_response_is_one_over_m_s_plus_c(config, design):
    m = config['virtual_model']['air.mass_kg']
    c = config['virtual_model']['air.damping_ns_m']
    s = 1j * design.frequencies_rad_s
    np.testing.assert_allclose(design.velocity_responses['virtual_model'].response,
                               1.0 / (m * s + c), rtol=1e-9)


def _exact_sweep(config, w, axes):
    """The analytic 2 DOF response at each ``(w, axis)`` point, as a measured sweep."""
    exact = np.array([analytic_velocity_response(config, 'two_dof', [wi], a)[0]
                      for wi, a in zip(w, axes)])
    return exact, check_sweep(config, FrequencyResponse('two_dof', w, axes, exact))


def test_check_sweep_compares_each_point_on_its_own_axis(config):
    w = np.array([1.0, 10.0, 30.0])
    axes = ('x', 'y', 'z')
    exact, chk = _exact_sweep(config, w, axes)
    assert chk.passed
    np.testing.assert_allclose(chk.gain_error_db, 0.0, atol=1e-9)
    np.testing.assert_allclose(chk.phase_error_deg, 0.0, atol=1e-9)
    # 0.6 dB too high at one point, 6 degrees late at another: both fail.
    off = exact.copy()
    off[0] *= 10 ** (0.6 / 20)
    off[2] *= np.exp(-1j * np.radians(6.0))
    chk = check_sweep(config, FrequencyResponse('two_dof', w, axes, off))
    assert not chk.passed
    assert chk.within_tolerance.tolist() == [False, True, False]
    assert chk.gain_error_db[0] == pytest.approx(0.6)
    assert chk.phase_error_deg[2] == pytest.approx(-6.0)
    # The z drive is slower than y: compared on y, the z point would be off by ~1.4 deg.
    y_only = analytic_velocity_response(config, 'two_dof', [30.0], 'y')[0]
    assert abs(np.degrees(np.angle(exact[2] / y_only))) > 1.0


def test_model_following_crossover_and_margins(config, design):
    wc, phase = _lead_loop(*_params(config, lead='model_following'))
    assert design.mf_margins.gain_crossover_rad_s == pytest.approx(wc, rel=1e-6)
    assert design.mf_margins.phase_margin_deg == pytest.approx(180.0 + phase, abs=1e-5)
    # docs/design.md, "The model-following controller": PM >= 45 deg, ten times the
    # paper's bandwidth.
    assert 180.0 + phase >= 45.0 and wc > 10 * design.margins.gain_crossover_rad_s


def test_model_following_in_air_is_the_virtual_model(config, design):
    # With the controller's T_m, K_m equal to the drive's, P_Dv D^-1 = 1 and G_mf = P_V.
    np.testing.assert_allclose(design.velocity_responses['model_following'].response,
                               design.velocity_responses['virtual_model'].response, rtol=1e-9)
    # With a wrong drive model it is not (the check can fail).
    off = {n: dict(p) for n, p in config.items()}
    off['admittance']['model_following.drive_time_constant_s'] = (0.01, 0.01, 0.01)
    w = np.array([30.0])
    ratio = analytic_velocity_response(off, 'model_following', w)[0] \
        / analytic_velocity_response(off, 'conventional', w)[0]
    assert abs(ratio - 1.0) > 0.05


def _zoh_drive_times_discrete_lead(dt, tm, km, k, alpha, t, w_i=0.0):
    """``(z, P_Dx(z) C(z))`` on 200 frequencies up to Nyquist, by hand from Eq 8 and 18.

    With ``w_i > 0`` the lead has model following's integral, ``k w_i dt / (z - 1)``
    (the error summed over the periods, each held).
    """
    w = np.logspace(-1, np.log10(np.pi / dt) - 0.01, 200)
    z = np.exp(1j * w * dt)
    a = np.exp(-dt / tm)
    # x' = x + T(1-a) v + K(dt - T(1-a)) u,  v' = a v + K(1-a) u.
    p_dx = (km * (dt - tm * (1 - a)) + tm * (1 - a) * km * (1 - a) / (z - a)) / (z - 1)
    b = np.exp(-dt / t)
    return z, p_dx * (k * alpha + k * (1 - alpha) * (1 - b) / (z - b) + k * w_i * dt / (z - 1))


def _assert_loop_equal(actual, expected, z, dt, rtol, integral):
    """``actual == expected`` to ``rtol``; with an ``integral``, below 10 rad/s to 1e-3.

    With model following's integral the loop has two poles at ``z = 1`` and its
    numerator nearly cancels there; the ZOH's ss2tf rounding (about 1e-8 of its
    coefficients) grows to about 1e-4 of ``L`` at 0.1 rad/s, where ``|L|`` is 10^5
    and far from any margin.
    """
    low = (np.angle(z) / dt < 10.0) & integral
    np.testing.assert_allclose(actual[~low], expected[~low], rtol=rtol)
    np.testing.assert_allclose(actual[low], expected[low], rtol=1e-3)


@pytest.mark.parametrize('controller', ['two_dof', 'model_following'])
def test_sampled_loop_is_the_zoh_of_the_drive_times_the_discrete_lead(config, controller):
    dt = config['drive_sim']['control_period_s']
    tm, km, *lead = _params(config, lead=FEEDBACK_LAWS[controller])
    loop = sampled_loop(config, controller, time_constant_scale=1.3, gain_scale=0.8,
                        extra_delay_s=2 * dt)
    tm, km = 1.3 * tm, 0.8 * km
    z, p_dx_lead = _zoh_drive_times_discrete_lead(dt, tm, km, *lead)
    expected = p_dx_lead * z**-2
    _assert_loop_equal(np.asarray(loop(z)).reshape(-1), expected, z, dt, rtol=1e-8,
                       integral=len(lead) == 4)


def _assert_margins_and_robustness(config, axis, gain_key):
    # docs/design.md: PM >= 45 deg and GM >= 10 dB on the nominal 1 kHz loop; stable
    # with the axis' drive T_m +-30 %, K_m +-20 % and up to 2 ms of extra delay.
    for controller in ('two_dof', 'model_following'):
        r = robustness(config, controller, axis)
        assert r.nominal.phase_margin_deg >= 45.0 and r.nominal.gain_margin_db >= 10.0
        assert r.stable and len(r.cases) == 27
        worst = r.worst('gain_margin_db')
        assert worst['margins'].gain_margin_db > 0.0
        assert (worst['time_constant_scale'], worst['gain_scale'], worst['extra_delay_s']) \
            == (1.3, 1.2, 0.002)
    # The grid can find an unstable loop: 30 times the gain goes unstable with 2 ms
    # more (so it reads this axis' gain).
    hot = {n: dict(p) for n, p in config.items()}
    hot['admittance'][gain_key] = 900.0
    assert not robustness(hot, 'model_following', axis).stable
    return hot


def test_margins_of_the_sampled_loops_and_their_robustness(config):
    _assert_margins_and_robustness(config, None, 'model_following.gain_per_s')


def test_bad_arguments(config):
    with pytest.raises(ValueError, match='extra_delay_s'):
        sampled_loop(config, 'two_dof', extra_delay_s=0.0005)
    with pytest.raises(ValueError, match='gain_scale'):
        sampled_loop(config, 'two_dof', gain_scale=0.0)
    with pytest.raises(ValueError, match='controller'):
        sampled_loop(config, 'conventional')
    with pytest.raises(ValueError, match='frequencies_rad_s'):
        loop_design(config, frequencies_rad_s=[1.0, -2.0])
    with pytest.raises(ValueError, match='axis'):
        loop_design(config, axis='w')
    with pytest.raises(ValueError, match='controller'):
        closed_loop_velocity(config, 'pid')


# Five axes: the rotational loop (axes: 5). Rotational numbers made different from
# every translational one, so a design that took a translational number would fail.
ROTATION_OVERRIDES = {
    'drive_sim': {'rotation.time_constant_s': (0.008, 0.012), 'rotation.gain': (0.9, 1.1)},
    'virtual_model': {'rotation.air.inertia_kg_m2': 0.04, 'rotation.air.damping_nms_rad': 0.6},
    'admittance': {'rotation.phase_lead.gain_per_s': 5.0, 'rotation.phase_lead.alpha': 1.8,
                   'rotation.phase_lead.time_constant_s': 0.3,
                   'rotation.model_following.gain_per_s': 20.0,
                   'rotation.model_following.drive_time_constant_s': (0.008, 0.012),
                   'rotation.model_following.drive_gain': (0.9, 1.1)},
}


@pytest.fixture(scope='module')
def config5():
    return load_config(CONFIG, axes=5)


@pytest.fixture(scope='module')
def config5_distinct():
    return load_config(CONFIG, ROTATION_OVERRIDES, axes=5)


def _rotation(config, axis):
    """The rotational numbers of ``axis``, read from the config by hand."""
    j = ('phi_y', 'phi_z').index(axis)
    drive, model, adm = config['drive_sim'], config['virtual_model'], config['admittance']
    return {'tm': drive['rotation.time_constant_s'][j], 'km': drive['rotation.gain'][j],
            'J': model['rotation.air.inertia_kg_m2'], 'c': model['rotation.air.damping_nms_rad'],
            'w_f': model['low_pass.cutoff_rad_s'],
            'lead': (adm['rotation.phase_lead.gain_per_s'], adm['rotation.phase_lead.alpha'],
                     adm['rotation.phase_lead.time_constant_s']),
            # The model-following lead: rotational gain, the translations' alpha, T
            # and integral corner.
            'mf_lead': (adm['rotation.model_following.gain_per_s'],
                        adm['model_following.alpha'], adm['model_following.time_constant_s'],
                        adm['model_following.integral_per_s']),
            'tm_mf': adm['rotation.model_following.drive_time_constant_s'][j],
            'km_mf': adm['rotation.model_following.drive_gain'][j]}


def _rotational_velocity_response(r, controller, w):
    """Torque -> angular velocity in air, from Eq 8, 9, 17, 18 and Fig 2/12 by hand.

    Eq 8 with the rotational drive: J_D(s) = K_m / (T_m s + 1) on the rate command.
    Eq 9 in air: J phi'' + c phi' = tau, so the reference rate is tau / (J s + c).
    Conventional: u = L_F(tau) / (J s + c).
    2 DOF: u = L_F(tau)/(J s + c) + C (tau / (s (J s + c)) - phi_d), phi_d = J_D u / s.
    Model following: u = (1 + T_m' s)/K_m' tau/(J s + c) + C_mf (...), same error.
    """
    s = 1j * np.asarray(w, dtype=float)
    drive = r['km'] / (r['tm'] * s + 1.0)
    ref_rate = 1.0 / (r['J'] * s + r['c'])
    low_pass = r['w_f'] / (s + r['w_f'])

    def lead(k, alpha, t, w_i=0.0):
        return k * (1.0 + alpha * t * s) / (1.0 + t * s) + k * w_i / s

    if controller == 'conventional':
        return drive * low_pass * ref_rate
    if controller == 'two_dof':
        ff, c = low_pass * ref_rate, lead(*r['lead'])
    else:
        ff, c = (1.0 + r['tm_mf'] * s) / r['km_mf'] * ref_rate, lead(*r['mf_lead'])
    # phi_d' = drive (ff + c (ref_rate/s - phi_d'/s)) solved for phi_d'.
    return drive * (ff + c * ref_rate / s) / (1.0 + drive * c / s)


@pytest.mark.parametrize('axis', ['phi_y', 'phi_z'])
@pytest.mark.parametrize('controller', ['conventional', 'two_dof', 'model_following'])
def test_rotational_closed_loops_are_the_hand_derived_ones(config5_distinct, controller, axis):
    w = np.logspace(-2, 3, 301)
    expected = _rotational_velocity_response(_rotation(config5_distinct, axis), controller, w)
    d = loop_design(config5_distinct, axis=axis, frequencies_rad_s=w)
    np.testing.assert_allclose(d.velocity_responses[controller].response, expected, rtol=1e-9)
    np.testing.assert_allclose(
        analytic_velocity_response(config5_distinct, controller, w, axis), expected, rtol=1e-9)
    # The ideal: 1/(J s + c) with the rotation's inertia and damping.
    r = _rotation(config5_distinct, axis)
    np.testing.assert_allclose(d.velocity_responses['virtual_model'].response,
                               1.0 / (r['J'] * 1j * w + r['c']), rtol=1e-9)


def test_rotational_design_is_not_the_translational_one(config5):
    # With the shipped numbers: the rotation's 1/c = 2 (rad/s)/(N m) against the
    # translations' 1/c = 0.05 (m/s)/N at low frequency (32 dB apart), and the
    # rotational drive's T_m = 5 ms, not y's 4.91 ms.
    r = _rotation(config5, 'phi_y')
    assert (r['J'], r['c'], r['tm']) == (0.05, 0.5, 0.005)
    w = np.array([0.01])
    d = loop_design(config5, axis='phi_y', frequencies_rad_s=w)
    for name in ('conventional', 'two_dof', 'model_following'):
        assert abs(d.velocity_responses[name].response[0]) == pytest.approx(1.0 / 0.5, rel=1e-3)
    assert d.parameters['drive.time_constant_s'] == 0.005 and d.parameters['rotation']
    assert loop_design(config5, axis='y').parameters['drive.time_constant_s'] == 0.00491


@pytest.mark.parametrize('axis', ['phi_y', 'phi_z'])
def test_rotational_margins_against_the_closed_form(config5_distinct, axis):
    r = _rotation(config5_distinct, axis)
    d = loop_design(config5_distinct, axis=axis)
    for margins, lead in ((d.margins, r['lead']), (d.mf_margins, r['mf_lead'])):
        wc, phase = _lead_loop(r['tm'], r['km'], *lead)
        assert margins.gain_crossover_rad_s == pytest.approx(wc, rel=1e-6)
        assert margins.phase_margin_deg == pytest.approx(180.0 + phase, abs=1e-5)


@pytest.mark.parametrize('controller', ['two_dof', 'model_following'])
def test_rotational_sampled_loop_is_the_zoh_of_the_rotational_drive(config5_distinct,
                                                                    controller):
    dt = config5_distinct['drive_sim']['control_period_s']
    r = _rotation(config5_distinct, 'phi_z')
    lead = r['lead' if controller == 'two_dof' else 'mf_lead']
    loop = sampled_loop(config5_distinct, controller, 'phi_z', time_constant_scale=0.7,
                        gain_scale=1.2, extra_delay_s=dt)
    tm, km = 0.7 * r['tm'], 1.2 * r['km']
    z, p_dx_lead = _zoh_drive_times_discrete_lead(dt, tm, km, *lead)
    # ss2tf of the ZOH rounds to about 1e-8 near z = 1 with these numbers.
    _assert_loop_equal(np.asarray(loop(z)).reshape(-1), p_dx_lead / z, z, dt, rtol=1e-7,
                       integral=len(lead) == 4)


@pytest.mark.parametrize('axis', ['phi_y', 'phi_z'])
def test_margins_of_the_rotational_loops_and_their_robustness(config5, axis):
    assert robustness(config5, 'two_dof', axis).axis == axis
    hot = _assert_margins_and_robustness(config5, axis, 'rotation.model_following.gain_per_s')
    assert robustness(hot, 'model_following', 'y').stable


def test_check_sweep_compares_rotational_points_on_their_own_axis(config5):
    w = np.array([1.0, 1.0, 10.0])
    axes = ('y', 'phi_y', 'phi_z')
    exact, chk = _exact_sweep(config5, w, axes)
    assert chk.passed
    rot = chk.select(('phi_y', 'phi_z'))
    assert rot.measured.axes == ('phi_y', 'phi_z') and rot.passed
    np.testing.assert_array_equal(rot.measured.frequencies_rad_s, [1.0, 10.0])
    # A translational response on phi_y is 32 dB off: the check sees it.
    wrong = exact.copy()
    wrong[1] = exact[0]
    assert check_sweep(config5, FrequencyResponse('two_dof', w, axes, wrong)) \
        .within_tolerance.tolist() == [True, False, True]


def test_a_rotation_needs_five_axes(config):
    for call in (lambda: loop_design(config, axis='phi_y'),
                 lambda: closed_loop_velocity(config, 'two_dof', 'phi_z'),
                 lambda: sampled_loop(config, 'two_dof', 'phi_y'),
                 lambda: robustness(config, 'model_following', 'phi_y'),
                 lambda: analytic_velocity_response(config, 'two_dof', [1.0], 'phi_y')):
        with pytest.raises(ValueError, match=r'axis phi_. is a rotation: it needs axes: 5') \
                as exc:
            call()
        assert '\n' not in str(exc.value)


def test_the_inverse_on_the_measured_velocity_would_not_keep_the_margins(config):
    # docs/design.md, "The model-following controller": u_k = (v_ref,k+1 - a v_d,k) /
    # ((1 - a) K_m) also puts the drive on v_ref,k+1, but adds a velocity feedback of
    # gain a/((1 - a) K_m) around the drive. Its loop, closed form of the ZOH drive
    # (velocity v' = b v + K (1 - b) u, b = exp(-dt/T_m)) with the lead's sampled loop:
    # 2 ms more delay at the nominal drive makes it unstable. The shipped law, on
    # v_ref,k, keeps the feed-forward out of the loop (stable in all 27 cases, above).
    import control
    dt = config['drive_sim']['control_period_s']
    tm, km = _params(config, lead='model_following')[:2]
    a = np.exp(-dt / tm)
    g_v = a / ((1.0 - a) * km)
    assert g_v == pytest.approx(tm / dt - 0.5, rel=0.01)

    def closed_loop_radius(extra_periods):
        p_dv = control.tf([km * (1.0 - a)], [1.0, -a], dt)
        delay = control.tf([1.0], [1.0] + [0.0] * extra_periods, dt)
        loop = control.minreal(sampled_loop(config, 'model_following',
                                            extra_delay_s=extra_periods * dt)
                               + g_v * p_dv * delay, verbose=False)
        return float(np.max(np.abs(control.feedback(loop, 1).poles())))

    assert closed_loop_radius(0) < 1.0
    assert closed_loop_radius(2) > 1.0
    assert robustness(config, 'model_following').stable


@pytest.mark.parametrize('controller', ['two_dof', 'model_following'])
def test_margins_with_a_delay_match_python_control_on_whole_periods(controller):
    # python-control reads the margins of the rational loop with z^-n; the
    # frequency-response reading of margins_with_delay must agree for tau = n dt.
    from chisel_analysis.design import StabilityMargins, margins_with_delay
    config = load_config(CONFIG)
    dt = config['drive_sim']['control_period_s']
    loop = sampled_loop(config, controller)
    for periods in (0, 1, 2, 3):
        expected = StabilityMargins.of(sampled_loop(config, controller,
                                                    extra_delay_s=periods * dt))
        got = margins_with_delay(loop, periods * dt, dt)
        assert got.phase_margin_deg == pytest.approx(expected.phase_margin_deg, rel=1e-6)
        assert got.gain_margin == pytest.approx(expected.gain_margin, rel=1e-6)
        assert got.gain_crossover_rad_s == pytest.approx(expected.gain_crossover_rad_s,
                                                         rel=1e-6)


def test_a_fractional_delay_costs_w_tau_of_phase_at_the_crossover():
    from chisel_analysis.design import margins_with_delay
    config = load_config(CONFIG)
    dt = config['drive_sim']['control_period_s']
    loop = sampled_loop(config, 'model_following')
    none = margins_with_delay(loop, 0.0, dt)
    tau = 0.00137
    delayed = margins_with_delay(loop, tau, dt)
    # |L| does not depend on the delay: same crossover, phase lower by w_gc tau.
    assert delayed.gain_crossover_rad_s == pytest.approx(none.gain_crossover_rad_s, rel=1e-9)
    assert none.phase_margin_deg - delayed.phase_margin_deg == pytest.approx(
        np.degrees(none.gain_crossover_rad_s * tau), rel=1e-6)
