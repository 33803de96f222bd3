"""Frequency response of the closed loop in air, measured and analytic (docs/design.md).

:func:`measure_velocity_response` drives the in-process simulator (the real
cores, in the real cycle order) with sine forces, one frequency per axis, and
fits the steady-state drive velocity; :func:`analytic_velocity_response`
evaluates ``s G_conv`` and ``s G_2dof`` of docs/design.md at ``s = j w``.
Computing only; ``chisel sweep`` prints and plots.
"""

from dataclasses import dataclass

import numpy as np

from chisel_common.topics import AXES

from .simulator import Simulation

__all__ = ['FrequencyResponse', 'analytic_velocity_response', 'measure_velocity_response',
           'DEFAULT_FREQUENCIES_RAD_S']

DEFAULT_FREQUENCIES_RAD_S = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 30.0)


@dataclass(frozen=True)
class FrequencyResponse:
    """Complex ``v_d / F`` [(m/s)/N] per frequency, for one controller and axis each."""

    controller: str
    frequencies_rad_s: np.ndarray
    axes: tuple
    response: np.ndarray

    @property
    def gain_db(self):
        """Gain in dB."""
        return 20.0 * np.log10(np.abs(self.response))

    @property
    def phase_deg(self):
        """Phase in degrees."""
        return np.degrees(np.angle(self.response))


def analytic_velocity_response(config, controller, frequencies_rad_s, axis='y'):
    """``s G(s)`` at ``s = j w`` for the conventional, 2 DOF or model-following loop in air.

    ``G_conv = P_Dv L_F P_V``,
    ``G_2dof = (P_Dv L_F P~_V + P_Dx C P_V) / (1 + P_Dx C)`` and
    ``G_mf = (P_Dv D^-1 + P_Dx C_mf) P_V / (1 + P_Dx C_mf)`` with the drive
    inverse ``D^-1 = (T_m' s + 1)/K_m'`` on the controller's own ``T_m'``, ``K_m'``
    (equal to the drive's: ``G_mf = P_V``), in the air situation (Table 1 (b):
    ``P_V = P~_V = 1/(m s^2 + c s)``). The law's discrete inverse, from ``v_ref,k`` to
    ``v_ref,k+1``, is this ``D^-1`` exactly at the sample instants (``P_Dv D^-1 = 1``,
    no period of lag); what the sampled loop adds is the held force sample, ``w dt/2``.
    """
    i = AXES.index(axis)
    drive, model, adm = config['drive_sim'], config['virtual_model'], config['admittance']
    s = 1j * np.asarray(frequencies_rad_s, dtype=float)
    tm, km = drive['time_constant_s'][i], drive['gain'][i]
    p_dv = km / (tm * s + 1.0)
    p_dx = p_dv / s
    w_f = model['low_pass.cutoff_rad_s']
    l_f = w_f / (s + w_f)
    p_v = 1.0 / (model['air.mass_kg'] * s * s + model['air.damping_ns_m'] * s)
    k, alpha, t = (adm['phase_lead.gain_per_s'], adm['phase_lead.alpha'],
                   adm['phase_lead.time_constant_s'])
    c = k * (1.0 + alpha * t * s) / (1.0 + t * s)
    if controller == 'conventional':
        g = p_dv * l_f * p_v
    elif controller == 'two_dof':
        g = (p_dv * l_f * p_v + p_dx * c * p_v) / (1.0 + p_dx * c)
    elif controller == 'model_following':
        k, alpha, t = (adm['model_following.gain_per_s'], adm['model_following.alpha'],
                       adm['model_following.time_constant_s'])
        c = k * (1.0 + alpha * t * s) / (1.0 + t * s)
        inverse = (adm['model_following.drive_time_constant_s'][i] * s + 1.0) \
            / adm['model_following.drive_gain'][i]
        g = (p_dv * inverse + p_dx * c) * p_v / (1.0 + p_dx * c)
    else:
        raise ValueError("controller must be 'two_dof', 'conventional' or 'model_following',"
                         f' got {controller!r}')
    return s * g


def measure_velocity_response(config, controller, frequencies_rad_s=DEFAULT_FREQUENCIES_RAD_S,
                              amplitude_n=0.01, settle_s=5.0, periods=1):
    """Measure ``v_d / F`` of the simulated loop, three frequencies per run.

    Each axis gets its own frequency: ``F = -A sin(w t)`` (the minus keeps the
    chisel moving away from the tissue, so every axis stays in air). After
    ``settle_s`` the last ``periods`` whole periods are fitted by least
    squares with ``sin``/``cos`` at ``w``, for force and velocity alike.

    The 1 kHz loop lags the continuous one by about one period ``dt`` (the
    force sample and the command are each held for a period, dt/2 each):
    1.7 degrees at 30 rad/s, inside the 5 degree acceptance of docs/design.md.

    Returns
    -------
    FrequencyResponse
        One entry per frequency; ``axes`` names the axis each was measured on.
    """
    config = {node: dict(p) for node, p in config.items()}
    config['admittance']['controller'] = controller
    dt = config['drive_sim']['control_period_s']
    freqs = np.asarray(frequencies_rad_s, dtype=float)
    response = np.zeros(freqs.size, dtype=complex)
    axes = []
    order = np.argsort(freqs)
    sim = Simulation(config)
    for group_start in range(0, freqs.size, 3):
        idx = order[group_start:group_start + 3]
        w = freqs[idx]
        window_s = periods * 2 * np.pi / w
        n = int(np.ceil((settle_s + window_s.max()) / dt))
        t = np.arange(n) * dt
        wrench = np.zeros((n, 6))
        wrench[:, :len(idx)] = -amplitude_n * np.sin(np.outer(t, w))
        run = sim.run(wrench)
        for lane, (j, wj, win) in enumerate(zip(idx, w, window_s)):
            m = int(round(win / dt))
            sel = slice(n - m, n)
            basis = np.column_stack([np.sin(wj * t[sel]), np.cos(wj * t[sel])])
            f_sc = np.linalg.lstsq(basis, run.wrench[sel, lane], rcond=None)[0]
            v_sc = np.linalg.lstsq(basis, run.drive_velocity_m_s[sel, lane], rcond=None)[0]
            # a sin + b cos = Re((b - j a) e^{j w t}): the phasor is b - j a.
            response[j] = complex(v_sc[1], -v_sc[0]) / complex(f_sc[1], -f_sc[0])
        axes.extend((int(j), AXES[lane]) for lane, j in enumerate(idx))
    axis_of = dict(axes)
    return FrequencyResponse(controller, freqs, tuple(axis_of[j] for j in range(freqs.size)),
                             response)
