"""Frequency response of the closed loop in air, measured and analytic (docs/design.md).

:func:`measure_velocity_response` drives the in-process simulator (the real
cores, in the real cycle order) with sine forces, one frequency per axis, and
fits the steady-state drive velocity; :func:`analytic_velocity_response`
evaluates ``s G_conv``, ``s G_2dof`` and ``s G_mf`` of docs/design.md at
``s = j w``. Computing only; ``chisel sweep`` prints and plots.

With ``axes: 5`` the rotations phi_y and phi_z run the same blocks with their
own numbers (:func:`axis_parameters`): inertia and damping of
``rotation.air.*``, the rotational drive's ``T_m``, ``K_m``, the rotational
leads; a torque [N m] in place of the force and an angular velocity [rad/s] in
place of the velocity.
"""

from dataclasses import dataclass

import numpy as np

from chisel_common.topics import AXES, ROTATION_AXES, WRENCH_COLUMNS, joint_names

from .simulator import Simulation

__all__ = ['FrequencyResponse', 'analytic_velocity_response', 'measure_velocity_response',
           'axis_parameters', 'DEFAULT_FREQUENCIES_RAD_S', 'ROTATION_AMPLITUDE_NM']

DEFAULT_FREQUENCIES_RAD_S = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 30.0)

#: Torque amplitude of a rotation's sweep [N m] (see :func:`measure_velocity_response`).
ROTATION_AMPLITUDE_NM = 0.005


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


def axis_parameters(config, axis=None):
    """Return the block parameters of one axis, translation or rotation, in SI units.

    Parameters
    ----------
    config : dict
        From :func:`chisel_analysis.config.load_config`.
    axis : str, optional
        One of ``x y z phi_y phi_z``; default the chiseling axis. A rotation
        needs ``axes: 5`` in the config.

    Returns
    -------
    dict
        The keys of the translations (``'air.mass_kg'`` holds a rotation's
        inertia [kg m^2], ``'air.damping_ns_m'`` its damping [N m s/rad], and
        so on): ``axis``, ``rotation`` (bool), ``drive.time_constant_s``,
        ``drive.gain``, ``low_pass.cutoff_rad_s``, ``air.mass_kg``,
        ``air.damping_ns_m``, ``phase_lead.gain_per_s``, ``.alpha``,
        ``.time_constant_s``, ``model_following.gain_per_s``, ``.alpha``,
        ``.time_constant_s``, ``.drive_time_constant_s``, ``.drive_gain``,
        ``velocity_limit``.

    Raises
    ------
    ValueError
        An unknown axis, or a rotation with ``axes: 3``.
    """
    drive, model, adm = config['drive_sim'], config['virtual_model'], config['admittance']
    axis = axis or model['chiseling_axis']
    names = joint_names(5)
    if axis not in names:
        raise ValueError(f"axis must be one of {', '.join(names)}, got {axis!r}")
    rotation = axis in ROTATION_AXES
    if rotation and drive['axes'] != 5:
        raise ValueError(f"axis {axis} is a rotation: it needs axes: 5 (the config has axes:"
                         f" {drive['axes']}; chisel bode/sweep --axes 5)")
    # Per-axis tuples of a group (x y z, or phi_y phi_z) are indexed within it.
    i = ROTATION_AXES.index(axis) if rotation else AXES.index(axis)
    r = 'rotation.' if rotation else ''
    return {
        'axis': axis, 'rotation': rotation,
        'drive.time_constant_s': drive[f'{r}time_constant_s'][i],
        'drive.gain': drive[f'{r}gain'][i],
        'low_pass.cutoff_rad_s': model['low_pass.cutoff_rad_s'],
        'air.mass_kg': model['rotation.air.inertia_kg_m2'] if rotation
        else model['air.mass_kg'],
        'air.damping_ns_m': model['rotation.air.damping_nms_rad'] if rotation
        else model['air.damping_ns_m'],
        'phase_lead.gain_per_s': adm[f'{r}phase_lead.gain_per_s'],
        'phase_lead.alpha': adm[f'{r}phase_lead.alpha'],
        'phase_lead.time_constant_s': adm[f'{r}phase_lead.time_constant_s'],
        'model_following.gain_per_s': adm[f'{r}model_following.gain_per_s'],
        # The model-following lead of every group has the translations' alpha, T and
        # integral corner (chisel_admittance.parameters).
        'model_following.alpha': adm['model_following.alpha'],
        'model_following.time_constant_s': adm['model_following.time_constant_s'],
        'model_following.integral_per_s': adm['model_following.integral_per_s'],
        'model_following.drive_time_constant_s':
            adm[f'{r}model_following.drive_time_constant_s'][i],
        'model_following.drive_gain': adm[f'{r}model_following.drive_gain'][i],
        'velocity_limit': adm['rotation.velocity_limit_rad_s'] if rotation
        else adm['velocity_limit_m_s'],
    }


def analytic_velocity_response(config, controller, frequencies_rad_s, axis='y'):
    """``s G(s)`` at ``s = j w`` for the conventional, 2 DOF or model-following loop in air.

    ``G_conv = P_Dv L_F P_V``,
    ``G_2dof = (P_Dv L_F P~_V + P_Dx C P_V) / (1 + P_Dx C)`` and
    ``G_mf = (P_Dv D^-1 + P_Dx C_mf) P_V / (1 + P_Dx C_mf)`` with the drive
    inverse ``D^-1 = (T_m' s + 1)/K_m'`` on the controller's own ``T_m'``, ``K_m'``
    (equal to the drive's: ``G_mf = P_V``), in the air situation (Table 1 (b):
    ``P_V = P~_V = 1/(m s^2 + c s)``). On a rotation (``phi_y``, ``phi_z``) the
    same forms with the rotational numbers (:func:`axis_parameters`). The law's
    discrete inverse, from ``v_ref,k`` to ``v_ref,k+1``, is this ``D^-1`` exactly at
    the sample instants (``P_Dv D^-1 = 1``, no period of lag); what the sampled loop
    adds is the held force sample, ``w dt/2``.
    """
    p = axis_parameters(config, axis)
    s = 1j * np.asarray(frequencies_rad_s, dtype=float)
    tm, km = p['drive.time_constant_s'], p['drive.gain']
    p_dv = km / (tm * s + 1.0)
    p_dx = p_dv / s
    w_f = p['low_pass.cutoff_rad_s']
    l_f = w_f / (s + w_f)
    p_v = 1.0 / (p['air.mass_kg'] * s * s + p['air.damping_ns_m'] * s)
    k, alpha, t = (p['phase_lead.gain_per_s'], p['phase_lead.alpha'],
                   p['phase_lead.time_constant_s'])
    c = k * (1.0 + alpha * t * s) / (1.0 + t * s)
    if controller == 'conventional':
        g = p_dv * l_f * p_v
    elif controller == 'two_dof':
        g = (p_dv * l_f * p_v + p_dx * c * p_v) / (1.0 + p_dx * c)
    elif controller == 'model_following':
        k, alpha, t = (p['model_following.gain_per_s'], p['model_following.alpha'],
                       p['model_following.time_constant_s'])
        w_i = p['model_following.integral_per_s']
        c = k * (1.0 + alpha * t * s) / (1.0 + t * s) + k * w_i / s
        inverse = (p['model_following.drive_time_constant_s'] * s + 1.0) \
            / p['model_following.drive_gain']
        g = (p_dv * inverse + p_dx * c) * p_v / (1.0 + p_dx * c)
    else:
        raise ValueError("controller must be 'two_dof', 'conventional' or 'model_following',"
                         f' got {controller!r}')
    return s * g


def measure_velocity_response(config, controller, frequencies_rad_s=DEFAULT_FREQUENCIES_RAD_S,
                              amplitude_n=0.01, settle_s=5.0, periods=1, axes=None,
                              amplitude_nm=ROTATION_AMPLITUDE_NM):
    """Measure ``v_d / F`` of the simulated loop, one frequency per axis and run.

    The translations among ``axes`` share the frequencies out, one each per
    run (three frequencies per run on x y z), and so do the rotations among
    them, in the same runs: with translations and rotations each frequency is
    measured once on a translation and once on a rotation. Each axis is driven
    by ``F = -A sin(w t)`` on its wrench column (fx fy fz, ty tz; the minus
    keeps the chisel moving away from the tissue, so every axis stays in air).
    After ``settle_s`` the last ``periods`` whole periods are fitted by least
    squares with ``sin``/``cos`` at ``w``, for force and velocity alike.

    The 1 kHz loop lags the continuous one by about one period ``dt`` (the
    force sample and the command are each held for a period, dt/2 each):
    1.7 degrees at 30 rad/s, inside the 5 degree acceptance of docs/design.md.

    Parameters
    ----------
    config : dict
        From :func:`chisel_analysis.config.load_config`.
    controller : str
    frequencies_rad_s : array_like
    amplitude_n : float
        Force amplitude on a translation [N].
    settle_s : float
        Simulated time before the fit window [s].
    periods : int
        Whole periods in the fit window.
    axes : sequence of str, optional
        The axes to measure on; default every joint of the config (x y z, and
        with ``axes: 5`` phi_y phi_z). A rotation needs ``axes: 5``.
    amplitude_nm : float
        Torque amplitude on a rotation [N m]. The analytic loop has no walls,
        limits or contact: the default 5 mN m moves a rotation at most about
        ``2 A / (c w)`` = 0.2 rad (11 degrees, inside the 60 degree walls) at
        0.1 rad/s and at most ``A / c`` = 10 mrad/s (the limit is 20.61 rad/s).

    Returns
    -------
    FrequencyResponse
        One entry per frequency and axis group: the translations' points in
        the order of ``frequencies_rad_s``, then the rotations'; ``axes``
        names the axis each was measured on.
    """
    config = {node: dict(p) for node, p in config.items()}
    config['admittance']['controller'] = controller
    names = joint_names(config['drive_sim']['axes'])
    axes = tuple(names if axes is None else axes)
    for axis in axes:
        axis_parameters(config, axis)  # unknown axis, or a rotation with axes: 3
    if len(set(axes)) != len(axes) or not axes:
        raise ValueError(f'axes must be distinct and not empty, got {axes}')
    dt = config['drive_sim']['control_period_s']
    freqs = np.asarray(frequencies_rad_s, dtype=float)
    order = np.argsort(freqs)
    groups = [(lanes, amp) for lanes, amp in
              ((tuple(a for a in axes if a in AXES), amplitude_n),
               (tuple(a for a in axes if a in ROTATION_AXES), amplitude_nm)) if lanes]
    points = {}   # (group, frequency index) -> response
    sim = Simulation(config)
    runs = max(-(-freqs.size // len(lanes)) for lanes, _ in groups)
    for r in range(runs):
        chunks = [(g, lanes, amp, order[r * len(lanes):(r + 1) * len(lanes)])
                  for g, (lanes, amp) in enumerate(groups)]
        chunks = [c for c in chunks if c[3].size]
        window_s = {g: periods * 2 * np.pi / freqs[idx] for g, _, _, idx in chunks}
        n = int(np.ceil((settle_s + max(w.max() for w in window_s.values())) / dt))
        t = np.arange(n) * dt
        wrench = np.zeros((n, 6))
        for g, lanes, amp, idx in chunks:
            cols = [WRENCH_COLUMNS[a] for a in lanes[:idx.size]]
            wrench[:, cols] = -amp * np.sin(np.outer(t, freqs[idx]))
        run = sim.run(wrench)
        for g, lanes, _, idx in chunks:
            for axis, j, win in zip(lanes, idx, window_s[g]):
                m = int(round(win / dt))
                sel = slice(n - m, n)
                wj = freqs[j]
                basis = np.column_stack([np.sin(wj * t[sel]), np.cos(wj * t[sel])])
                f_sc = np.linalg.lstsq(basis, run.wrench[sel, WRENCH_COLUMNS[axis]],
                                       rcond=None)[0]
                v_sc = np.linalg.lstsq(basis, run.drive_velocity_m_s[sel, names.index(axis)],
                                       rcond=None)[0]
                # a sin + b cos = Re((b - j a) e^{j w t}): the phasor is b - j a.
                points[g, int(j)] = (axis, complex(v_sc[1], -v_sc[0])
                                     / complex(f_sc[1], -f_sc[0]))
    keys = [(g, j) for g in range(len(groups)) for j in range(freqs.size)]
    return FrequencyResponse(controller, np.concatenate([freqs] * len(groups)),
                             tuple(points[k][0] for k in keys),
                             np.array([points[k][1] for k in keys], dtype=complex))
