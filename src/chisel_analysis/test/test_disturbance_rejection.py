"""Eq 1 and Eq 7 on the simulator: a constant drive disturbance, no operator force.

With ``F = 0`` the models stay at rest, so the drive's position is the response
to the disturbance ``d`` alone:

- conventional (Eq 1): ``X_d = P_D D``; ``P_D = K_m / (s (T_m s + 1))`` integrates
  a constant ``d``: ``x_d(t) = K_m d (t - T_m (1 - e^{-t/T_m}))``, a ramp;
- 2 DOF (Eq 2): ``X_d = P_D / (1 + P_D C) D``, whose DC gain is ``1 / C(0) = 1/k``
  (the integrator of ``P_D`` makes ``P_D C >> 1`` at DC, Eq 7's premise):
  ``x_d -> d / k`` for any ``K_m``; so does model following with its integral
  action off (``model_following.integral_per_s: 0``);
- model following with integral action (``C_mf = k (1 + alpha T s)/(1 + T s) +
  k w_i / s``): ``P_D C_mf`` has two integrators at DC, so by the final value
  theorem ``x_d -> 0``, at the rate of the slowest root of ``s^2 (T_m s + 1)
  (T s + 1) + K_m k ((alpha T s + 1) s + w_i (T s + 1)) = 0``.

Axes other than the disturbed one and the tissue stay out of it (d on x, in air).
"""

import numpy as np
import pytest
from scipy import signal

from chisel_analysis.config import load_config
from chisel_analysis.simulator import Simulation

from conftest import CONFIG

DT = 0.001
D = 0.5e-3          # [m/s] a Coulomb-sized velocity disturbance on x
N = 6000


def _run(controller, **admittance):
    config = load_config(CONFIG, {'admittance': {'controller': controller, **admittance}},
                         axes=3)
    disturbance = np.zeros((N, 3))
    disturbance[:, 0] = D
    return config, Simulation(config).run(np.zeros((N, 6)), disturbance=disturbance)


def test_conventional_control_integrates_the_disturbance_eq1():
    config, run = _run('conventional')
    tm = config['drive_sim']['time_constant_s'][0]
    km = config['drive_sim']['gain'][0]
    x0 = config['drive_sim']['initial_position_m'][0]
    t = np.arange(N) * DT
    expected = x0 + km * D * (t - tm * (1.0 - np.exp(-t / tm)))
    np.testing.assert_allclose(run.drive_position_m[:, 0], expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize('controller, lead', [('two_dof', 'phase_lead'),
                                              ('model_following', 'model_following')])
def test_the_position_feedback_holds_it_at_d_over_k_eq7(controller, lead):
    # Model following's integral action off: its lead alone, Eq 7's d / k.
    extra = {'model_following.integral_per_s': 0.0} if controller == 'model_following' else {}
    config, run = _run(controller, **extra)
    k = config['admittance'][f'{lead}.gain_per_s']
    x0 = config['drive_sim']['initial_position_m'][0]
    offset = run.drive_position_m[:, 0] - x0
    # Settled after many lead time constants (T = 0.42 s for 2 DOF): d / k, not a ramp.
    assert offset[-1] == pytest.approx(D / k, rel=1e-3)
    assert abs(offset[-1] - offset[-500]) < 1e-3 * D / k
    # Conventional has drifted K_m d t by then: the feedback rejects it by k t.
    assert offset[-1] < D * N * DT / 10


def test_model_following_integral_action_removes_the_offset():
    config, run = _run('model_following')
    adm, drive = config['admittance'], config['drive_sim']
    k, alpha, t_lead = (adm['model_following.gain_per_s'], adm['model_following.alpha'],
                        adm['model_following.time_constant_s'])
    w_i = adm['model_following.integral_per_s']
    assert w_i > 0.0
    tm, km = drive['time_constant_s'][0], drive['gain'][0]
    offset = run.drive_position_m[:, 0] - drive['initial_position_m'][0]
    # It is first held near d / k, as without the integral ...
    assert 0.5 * D / k < offset.max() < 1.5 * D / k
    # ... then the integral takes d out: x_d -> 0 (final value theorem).
    assert abs(offset[-1]) < 1e-3 * D / k
    # And along the closed form: X_d = d K_m (T s + 1) / char(s), char(s) =
    # s^2 (T_m s + 1)(T s + 1) + K_m k ((alpha T s + 1) s + w_i (T s + 1)), the
    # continuous loop (the 1 kHz ZOH and the period of measurement delay move it
    # by under 2 % of its peak).
    char = np.polyadd(np.polymul([1.0, 0.0, 0.0], np.polymul([tm, 1.0], [t_lead, 1.0])),
                      km * k * np.polyadd(np.polymul([alpha * t_lead, 1.0], [1.0, 0.0]),
                                          w_i * np.array([t_lead, 1.0])))
    assert np.all(np.roots(char).real < 0.0)
    t = np.arange(N) * DT
    _, expected = signal.impulse(signal.lti(D * km * np.array([t_lead, 1.0]), char), T=t)
    np.testing.assert_allclose(offset, expected, rtol=0, atol=0.02 * expected.max())
