"""Frequency-domain design of the feedback loops (paper section 7, Fig 11), with python-control.

Computing only (no matplotlib); ``chisel bode`` prints the margins and
:func:`chisel_analysis.plot.plot_bode` draws a :class:`LoopDesign`.

* Open loops of the position feedback: ``P_Dx C`` (with the phase lead, Eq 18)
  and ``P_Dx k`` (the lead replaced by its gain ``k``), ``P_Dx = K_m/(s (T_m s + 1))``
  (Eq 8); their gain and phase margins and crossover frequencies.
* Closed loops in air, force -> drive velocity, built from the block diagrams
  (Fig 2 and Fig 12) with :func:`control.interconnect`, not from the closed-form
  expressions: ``s G_conv``, ``s G_2dof`` and the ideal ``s P_V``. They must
  equal the closed forms of docs/design.md
  (:func:`chisel_analysis.sweep.analytic_velocity_response`) to rounding; the
  tests check that.
* The model-following controller (docs/design.md, *The model-following
  controller*): its open loop ``P_Dx C_mf``, and its closed loop in air, whose
  feed-forward is the drive inverse ``(v_ref + T_m a_ref)/K_m`` with the
  controller's own ``T_m``, ``K_m`` (equal to the drive's: ``s G_mf = s P_V``).
* :func:`sampled_loop` and :func:`robustness`: the feedback loops as the 1 kHz
  loop runs them (exact ZOH of Eq 8 and of the lead, ``z``-domain), with the
  drive's ``T_m`` and ``K_m`` scaled and extra periods of delay; margins and
  closed-loop poles over the perturbations of docs/design.md.
* :func:`check_sweep` compares a measured :class:`~chisel_analysis.sweep.FrequencyResponse`
  with these closed loops (per point, on the axis it was measured on) against
  the tolerances of docs/design.md, *Acceptance figures* (0.5 dB, 5 degrees).

Every function takes an ``axis``: a translation ``x y z``, or with ``axes: 5``
a rotation ``phi_y phi_z``, whose blocks have the same form with the rotational
numbers (:func:`chisel_analysis.sweep.axis_parameters`: inertia and damping of
``rotation.air.*``, the rotational drive, the rotational leads); asking for a
rotation with ``axes: 3`` is a ``ValueError``.

Everything is continuous time. The 1 kHz loop adds about one period of lag
(see ``sweep.measure_velocity_response``), which moves the phase margin by
``w_c dt`` (0.23 degrees at 4 rad/s) and makes the gain margin finite at
hundreds of rad/s; neither matters for this design.
"""

from dataclasses import dataclass
import warnings

import control
import numpy as np

from .sweep import FrequencyResponse, axis_parameters

__all__ = ['StabilityMargins', 'LoopDesign', 'SweepCheck', 'loop_design',
           'closed_loop_velocity', 'check_sweep', 'sampled_loop', 'robustness', 'Robustness',
           'DEFAULT_DESIGN_FREQUENCIES_RAD_S', 'GAIN_TOLERANCE_DB', 'PHASE_TOLERANCE_DEG',
           'FEEDBACK_LAWS', 'PERTURBATIONS', 'device_delay_s', 'device_margins',
           'margins_with_delay']

#: Frequency grid of :func:`loop_design` [rad/s]: Fig 11's range and beyond 1/T_m.
DEFAULT_DESIGN_FREQUENCIES_RAD_S = np.logspace(-2, 3, 501)

#: docs/design.md, *Acceptance figures*: the measured closed loop must match the analytic
#: one this closely.
GAIN_TOLERANCE_DB = 0.5
PHASE_TOLERANCE_DEG = 5.0

CLOSED_LOOPS = ('virtual_model', 'conventional', 'two_dof', 'model_following')

#: The laws with a position feedback, and the prefix of their lead's parameters (keys of
#: :func:`chisel_analysis.sweep.axis_parameters`, which maps a rotation to ``rotation.*``).
FEEDBACK_LAWS = {'two_dof': 'phase_lead', 'model_following': 'model_following'}

#: docs/design.md, *The model-following controller*: the drive's time constant and
#: gain scaled by these factors, and this many extra periods of loop delay (2 ms at 1 kHz).
PERTURBATIONS = {'time_constant_scale': (0.7, 1.0, 1.3), 'gain_scale': (0.8, 1.0, 1.2),
                 'extra_delay_s': (0.0, 0.001, 0.002)}


@dataclass(frozen=True)
class StabilityMargins:
    """Gain and phase margins of an open loop ``L`` (unity negative feedback).

    ``gain_margin`` is a factor (``inf`` when the phase never reaches -180
    degrees, as for ``P_Dx C``); ``phase_crossover_rad_s`` is then ``nan``.
    """

    gain_margin: float
    phase_margin_deg: float
    gain_crossover_rad_s: float      # |L(j w)| = 1
    phase_crossover_rad_s: float     # arg L(j w) = -180 deg
    stability_margin: float          # min |1 + L(j w)|
    stability_margin_rad_s: float

    @property
    def gain_margin_db(self):
        """Gain margin in dB (``inf`` if unbounded)."""
        return float(20.0 * np.log10(self.gain_margin))

    @classmethod
    def of(cls, open_loop):
        """Margins of ``open_loop`` by :func:`control.stability_margins`."""
        with warnings.catch_warnings():
            # Discrete loops: python-control notes it evaluates on the unit circle.
            warnings.filterwarnings('ignore', message='stability_margins: Falling back')
            gm, pm, sm, wpc, wgc, wms = control.stability_margins(open_loop)
        return cls(float(gm), float(pm), float(wgc), float(wpc), float(sm), float(wms))


@dataclass(frozen=True)
class LoopDesign:
    """The loop design of one axis: transfer functions, margins and responses.

    Responses are complex arrays over ``frequencies_rad_s``.
    ``velocity_responses`` holds, as :class:`~chisel_analysis.sweep.FrequencyResponse`
    ``v / F`` [(m/s)/N] in air, ``'virtual_model'`` (``s P_V``, what the drive
    should do), ``'conventional'`` (``s G_conv``), ``'two_dof'`` (``s G_2dof``) and
    ``'model_following'`` (``s G_mf``). The ``mf_`` fields are the model-following
    law's open loop ``P_Dx C_mf``. On a rotation the responses are angular
    velocity over torque [(rad/s)/(N m)] and ``parameters`` holds the rotational
    numbers under the translations' keys (:func:`chisel_analysis.sweep.axis_parameters`).
    """

    axis: str
    frequencies_rad_s: np.ndarray
    drive_position: control.TransferFunction      # P_Dx
    phase_lead: control.TransferFunction          # C
    open_loop: control.TransferFunction           # P_Dx C
    open_loop_gain_only: control.TransferFunction  # P_Dx k
    margins: StabilityMargins
    margins_gain_only: StabilityMargins
    open_loop_response: np.ndarray
    open_loop_gain_only_response: np.ndarray
    phase_lead_response: np.ndarray
    closed_loops: dict                            # name -> control.StateSpace, F -> v_d
    velocity_responses: dict                      # name -> FrequencyResponse
    parameters: dict                              # the block parameters used, SI units
    mf_open_loop: control.TransferFunction = None  # P_Dx C_mf
    mf_margins: StabilityMargins = None
    mf_open_loop_response: np.ndarray = None

    def summary(self):
        """Margins and crossovers as a JSON-ready dict."""
        def m(x):
            return {'gain_margin_db': x.gain_margin_db,
                    'phase_margin_deg': x.phase_margin_deg,
                    'gain_crossover_rad_s': x.gain_crossover_rad_s,
                    'phase_crossover_rad_s': x.phase_crossover_rad_s}
        return {'axis': self.axis, 'with_phase_lead': m(self.margins),
                'gain_only': m(self.margins_gain_only),
                'model_following': m(self.mf_margins)}


@dataclass(frozen=True)
class SweepCheck:
    """A measured closed-loop response against the analytic one, point by point."""

    measured: FrequencyResponse
    analytic: FrequencyResponse       # at each point's own axis
    gain_error_db: np.ndarray         # measured - analytic
    phase_error_deg: np.ndarray       # wrapped to (-180, 180]
    gain_tolerance_db: float
    phase_tolerance_deg: float

    @property
    def within_tolerance(self):
        """Per point: both deviations inside the tolerances."""
        return (np.abs(self.gain_error_db) <= self.gain_tolerance_db) \
            & (np.abs(self.phase_error_deg) <= self.phase_tolerance_deg)

    @property
    def passed(self):
        """Every point inside the tolerances."""
        return bool(np.all(self.within_tolerance))

    def select(self, axes):
        """Return the points measured on ``axes`` only, as a :class:`SweepCheck`."""
        keep = np.array([a in axes for a in self.measured.axes], dtype=bool)

        def part(r):
            return FrequencyResponse(r.controller, np.asarray(r.frequencies_rad_s)[keep],
                                     tuple(a for a, k in zip(r.axes, keep) if k),
                                     np.asarray(r.response)[keep])
        return SweepCheck(part(self.measured), part(self.analytic), self.gain_error_db[keep],
                          self.phase_error_deg[keep], self.gain_tolerance_db,
                          self.phase_tolerance_deg)


def _lead_tf(k, alpha, t, w_i, name):
    """``k (1 + alpha T s)/(1 + T s)`` (Eq 18), ``+ k w_i / s`` when ``w_i > 0``."""
    if w_i > 0.0:
        return control.tf([k * alpha * t, k * (1.0 + w_i * t), k * w_i], [t, 1.0, 0.0],
                          inputs='e', outputs='u_fb', name=name)
    return control.tf([k * alpha * t, k], [t, 1.0], inputs='e', outputs='u_fb', name=name)


def _blocks(config, axis):
    """Build the blocks of one axis as python-control systems with named signals."""
    p = axis_parameters(config, axis)
    axis = p['axis']
    tm, km = p['drive.time_constant_s'], p['drive.gain']
    w_f = p['low_pass.cutoff_rad_s']
    m, c = p['air.mass_kg'], p['air.damping_ns_m']
    k, alpha, t = (p['phase_lead.gain_per_s'], p['phase_lead.alpha'],
                   p['phase_lead.time_constant_s'])
    k_mf, alpha_mf, t_mf = (p['model_following.gain_per_s'], p['model_following.alpha'],
                            p['model_following.time_constant_s'])
    w_i = p['model_following.integral_per_s']
    tm_mf = p['model_following.drive_time_constant_s']
    km_mf = p['model_following.drive_gain']
    return axis, {
        # Eq 8: state (x, v), both measured.
        'drive': control.ss([[0.0, 1.0], [0.0, -1.0 / tm]], [[0.0], [km / tm]],
                            np.eye(2), np.zeros((2, 1)),
                            inputs='u', outputs=['x_d', 'v_d'], name='drive'),
        # Eq 17.
        'low_pass': control.ss([[-w_f]], [[w_f]], [[1.0]], [[0.0]],
                               inputs='F', outputs='F_v', name='low_pass'),
        # Eq 12 (air, Table 1 (b); a rotation: J, c of rotation.air.*): the proper
        # model on the raw force gives the
        # reference; on F_v it is the conventional command. In air the modified
        # model (Eq 19) is the same system.
        # a_ref = (F - c v_ref)/m too, for the model-following feed-forward.
        'reference': control.ss([[0.0, 1.0], [0.0, -c / m]], [[0.0], [1.0 / m]],
                                [[1.0, 0.0], [0.0, 1.0], [0.0, -c / m]], [[0.0], [0.0], [1.0 / m]],
                                inputs='F', outputs=['x_ref', 'v_ref', 'a_ref'],
                                name='reference'),
        'feedforward': control.ss([[0.0, 1.0], [0.0, -c / m]], [[0.0], [1.0 / m]],
                                  np.eye(2), np.zeros((2, 1)),
                                  inputs='F_v', outputs=['x_ff', 'v_ff'], name='feedforward'),
        # Eq 18.
        'phase_lead': _lead_tf(k, alpha, t, 0.0, name='phase_lead'),
        # The same form, plus integral action k w_i / s when w_i > 0.
        'mf_lead': _lead_tf(k_mf, alpha_mf, t_mf, w_i, name='mf_lead'),
        # The drive inverse of the model-following law, with its own T_m, K_m.
        'inverse': control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)),
                              [[1.0 / km_mf, tm_mf / km_mf]], inputs=['v_ref', 'a_ref'],
                              outputs='u_ff', name='inverse'),
        'params': {'drive.time_constant_s': tm, 'drive.gain': km,
                   'low_pass.cutoff_rad_s': w_f, 'air.mass_kg': m, 'air.damping_ns_m': c,
                   'phase_lead.gain_per_s': k, 'phase_lead.alpha': alpha,
                   'phase_lead.time_constant_s': t,
                   'model_following.gain_per_s': k_mf, 'model_following.alpha': alpha_mf,
                   'model_following.time_constant_s': t_mf,
                   'model_following.integral_per_s': w_i,
                   'model_following.drive_time_constant_s': tm_mf,
                   'model_following.drive_gain': km_mf, 'rotation': p['rotation']},
    }


def closed_loop_velocity(config, controller, axis=None):
    """Force -> drive velocity in air of one controller, from its block diagram.

    Parameters
    ----------
    config : dict
        From :func:`chisel_analysis.config.load_config`.
    controller : {'two_dof', 'conventional', 'model_following', 'virtual_model'}
        ``'virtual_model'`` is the ideal: the reference ``v[P_V(F)]`` itself.
    axis : str, optional
        Default: the chiseling axis; ``phi_y``, ``phi_z`` need ``axes: 5``.

    Returns
    -------
    control.StateSpace
        Input ``F`` [N], output ``v_d`` [m/s] (``v_ref`` for the virtual model);
        on a rotation torque [N m] to angular velocity [rad/s].
    """
    _, b = _blocks(config, axis)
    if controller == 'virtual_model':
        return control.interconnect([b['reference']], inputs='F', outputs='v_ref',
                                    check_unused=False)
    if controller == 'conventional':
        # Fig 2: u = v[P_V(F_v)].
        link = control.summing_junction(inputs=['v_ff'], output='u', name='u_sum')
        return control.interconnect([b['low_pass'], b['feedforward'], link, b['drive']],
                                    inputs='F', outputs='v_d', check_unused=False)
    if controller == 'two_dof':
        # Fig 12: u = v[P~_V(F_v)] + C (x[P_V(F)] - x_d).
        err = control.summing_junction(inputs=['x_ref', '-x_d'], output='e', name='e_sum')
        cmd = control.summing_junction(inputs=['v_ff', 'u_fb'], output='u', name='u_sum')
        return control.interconnect(
            [b['low_pass'], b['reference'], b['feedforward'], err, b['phase_lead'], cmd,
             b['drive']], inputs='F', outputs='v_d', check_unused=False)
    if controller == 'model_following':
        # u = (v_ref + T_m a_ref)/K_m + C_mf (x[P_V(F)] - x_d): the continuous form of
        # the law's inverse from v_ref,k to v_ref,k+1 (exact at the sample instants).
        err = control.summing_junction(inputs=['x_ref', '-x_d'], output='e', name='e_sum')
        cmd = control.summing_junction(inputs=['u_ff', 'u_fb'], output='u', name='u_sum')
        return control.interconnect(
            [b['reference'], b['inverse'], err, b['mf_lead'], cmd, b['drive']],
            inputs='F', outputs='v_d', check_unused=False)
    raise ValueError("controller must be 'two_dof', 'conventional', 'model_following' or"
                     f" 'virtual_model', got {controller!r}")


def _response(system, frequencies_rad_s):
    # Direct evaluation at s = j w (no polynomial fitting, no unwrapping).
    return np.asarray(system(1j * np.asarray(frequencies_rad_s, dtype=float)),
                      dtype=complex).reshape(-1)


def loop_design(config, axis=None, frequencies_rad_s=None):
    """Compute the Fig 11 design of one axis with the configured parameters.

    Parameters
    ----------
    config : dict
        From :func:`chisel_analysis.config.load_config`.
    axis : str, optional
        Default: the chiseling axis; ``phi_y``, ``phi_z`` need ``axes: 5``.
    frequencies_rad_s : array_like, optional
        Default :data:`DEFAULT_DESIGN_FREQUENCIES_RAD_S`.

    Returns
    -------
    LoopDesign
    """
    axis, b = _blocks(config, axis)
    w = np.asarray(DEFAULT_DESIGN_FREQUENCIES_RAD_S if frequencies_rad_s is None
                   else frequencies_rad_s, dtype=float)
    if w.ndim != 1 or w.size == 0 or not np.all(np.isfinite(w)) or np.any(w <= 0.0):
        raise ValueError('frequencies_rad_s must be a non-empty 1-D array of positive numbers')
    p = b['params']
    p_dx = control.tf([p['drive.gain']], [p['drive.time_constant_s'], 1.0, 0.0])
    lead = control.tf(b['phase_lead'].num[0][0], b['phase_lead'].den[0][0])
    open_loop = p_dx * lead
    gain_only = p_dx * p['phase_lead.gain_per_s']
    mf_open_loop = p_dx * control.tf(b['mf_lead'].num[0][0], b['mf_lead'].den[0][0])
    closed = {name: closed_loop_velocity(config, name, axis) for name in CLOSED_LOOPS}
    responses = {name: FrequencyResponse(name, w, (axis,) * w.size, _response(sys, w))
                 for name, sys in closed.items()}
    return LoopDesign(axis, w, p_dx, lead, open_loop, gain_only,
                      StabilityMargins.of(open_loop), StabilityMargins.of(gain_only),
                      _response(open_loop, w), _response(gain_only, w), _response(lead, w),
                      closed, responses, dict(p), mf_open_loop,
                      StabilityMargins.of(mf_open_loop), _response(mf_open_loop, w))


def sampled_loop(config, controller, axis=None, time_constant_scale=1.0, gain_scale=1.0,
                 extra_delay_s=0.0):
    """Return the open loop of a law's position feedback as the 1 kHz loop runs it.

    ``L(z) = P_Dx(z) C(z) z^-n``: ``P_Dx(z)`` the exact ZOH of Eq 8 (command held
    over a period, position measured at the next sample: one period from command
    to measurement), ``C(z) = k alpha + k (1 - alpha) (1 - a)/(z - a)``,
    ``a = exp(-dt/T)``, as :class:`~chisel_admittance.phase_lead.PhaseLead`
    computes it, and ``n`` extra periods of delay.

    Parameters
    ----------
    config : dict
        From :func:`chisel_analysis.config.load_config`.
    controller : {'two_dof', 'model_following'}
    axis : str, optional
        Default: the chiseling axis; on ``phi_y``, ``phi_z`` (``axes: 5``) the
        rotational drive and the rotational lead.
    time_constant_scale, gain_scale : float
        The drive's ``T_m`` and ``K_m`` times these (> 0); the controller keeps its own.
    extra_delay_s : float
        Extra loop delay [s], >= 0, a whole number of control periods.

    Returns
    -------
    control.TransferFunction
        Discrete time, sample time the control period.
    """
    if controller not in FEEDBACK_LAWS:
        raise ValueError(f"controller must be one of {', '.join(FEEDBACK_LAWS)},"
                         f' got {controller!r}')
    for name, value in (('time_constant_scale', time_constant_scale),
                        ('gain_scale', gain_scale)):
        if not (np.isfinite(value) and value > 0.0):
            raise ValueError(f'{name} must be finite and > 0, got {value}')
    p = axis_parameters(config, axis)
    dt = config['drive_sim']['control_period_s']
    periods = extra_delay_s / dt
    if not (np.isfinite(periods) and periods >= 0.0 and abs(periods - round(periods)) < 1e-9):
        raise ValueError(f'extra_delay_s must be a whole number (>= 0) of control periods'
                         f' ({dt:g} s), got {extra_delay_s}')
    tm = p['drive.time_constant_s'] * time_constant_scale
    km = p['drive.gain'] * gain_scale
    drive = control.ss([[0.0, 1.0], [0.0, -1.0 / tm]], [[0.0], [km / tm]], [[1.0, 0.0]], [[0.0]])
    p_dx = control.ss2tf(control.sample_system(drive, dt, 'zoh'))
    prefix = FEEDBACK_LAWS[controller]
    k, alpha = p[f'{prefix}.gain_per_s'], p[f'{prefix}.alpha']
    a = np.exp(-dt / p[f'{prefix}.time_constant_s'])
    lead = control.tf([k * alpha, -k * alpha * a + k * (1.0 - alpha) * (1.0 - a)], [1.0, -a], dt)
    w_i = p.get(f'{prefix}.integral_per_s', 0.0)
    if w_i > 0.0:
        # PhaseLead's integral: output k w_i s_k, s_k+1 = s_k + dt e_k.
        lead = lead + control.tf([k * w_i * dt], [1.0, -1.0], dt)
    delay = control.tf([1.0], [1.0] + [0.0] * int(round(periods)), dt)
    return p_dx * lead * delay


def device_delay_s(config):
    """Return the device's total loop delay [s]: command in plus measurement out.

    Both delays of the drive (docs/design.md, *The device model*) sit in the
    feedback loop: the command reaches the drive ``delay.command_s`` late and its
    measured position comes back ``delay.measurement_s`` late.
    """
    drive = config['drive_sim']
    return float(drive.get('delay.command_s', 0.0) + drive.get('delay.measurement_s', 0.0))


def margins_with_delay(open_loop, delay_s, dt, num=20001):
    """Margins of a discrete ``open_loop`` times ``exp(-j w delay_s)``, any delay.

    A delay of a fraction of a period has no rational ``z`` form; its effect on
    the loop's frequency response is exact, ``L(e^{j w dt}) e^{-j w tau}``, so
    the margins are read off that response on a dense logarithmic grid up to
    the Nyquist frequency (crossings interpolated linearly in log frequency).
    """
    w = np.logspace(-2, np.log10(np.pi / dt), num)
    response = np.asarray(open_loop(np.exp(1j * w * dt))).ravel() * np.exp(-1j * w * delay_s)
    mag = np.abs(response)
    phase = np.unwrap(np.angle(response))
    # Bring the phase near the origin into (-2 pi, 0]: L starts at -90 deg (an integrator).
    phase -= 2.0 * np.pi * np.floor((phase[0] + np.pi) / (2.0 * np.pi) + 0.5)

    def crossing(values, level):
        idx = np.nonzero((values[:-1] - level) * (values[1:] - level) <= 0.0)[0]
        if idx.size == 0:
            return None
        i = idx[0]
        f = (level - values[i]) / (values[i + 1] - values[i]) if values[i + 1] != values[i] \
            else 0.0
        return i, f

    def at(values, i, f):
        return values[i] + f * (values[i + 1] - values[i])

    logw = np.log(w)
    gc = crossing(np.log(mag), 0.0)
    pc = crossing(phase, -np.pi)
    wgc = float(np.exp(at(logw, *gc))) if gc else float('nan')
    pm = float(np.degrees(np.pi + at(phase, *gc))) if gc else float('inf')
    wpc = float(np.exp(at(logw, *pc))) if pc else float('nan')
    gm = float(1.0 / np.exp(at(np.log(mag), *pc))) if pc else float('inf')
    distance = np.abs(1.0 + response)
    k = int(np.argmin(distance))
    return StabilityMargins(gm, pm, wgc, wpc, float(distance[k]), float(w[k]))


def device_margins(config, controller, axis=None):
    """Margins of a law's feedback loop on the configured device.

    :func:`sampled_loop` with the config's drive (its ``T_m``, ``K_m``: a device
    file sets them) and the device's delay (:func:`device_delay_s`, any value,
    by :func:`margins_with_delay`).
    """
    dt = config['drive_sim']['control_period_s']
    return margins_with_delay(sampled_loop(config, controller, axis), device_delay_s(config), dt)


@dataclass(frozen=True)
class Robustness:
    """A law's sampled feedback loop over the drive perturbations of :data:`PERTURBATIONS`.

    ``cases`` holds one dict per combination: the scales, the extra delay, the
    :class:`StabilityMargins` and the largest closed-loop pole radius (< 1: stable).
    """

    controller: str
    axis: str
    nominal: StabilityMargins          # no perturbation, no extra delay
    cases: list

    @property
    def stable(self):
        """Every perturbed closed loop has its poles inside the unit circle."""
        return all(c['pole_radius'] < 1.0 for c in self.cases)

    def worst(self, key):
        """Return the case with the smallest ``'phase_margin_deg'`` or ``'gain_margin_db'``."""
        return min(self.cases, key=lambda c: getattr(c['margins'], key))


def robustness(config, controller, axis=None, perturbations=None):
    """Margins and closed-loop poles of :func:`sampled_loop` over the perturbations.

    Parameters
    ----------
    perturbations : dict, optional
        Default :data:`PERTURBATIONS`: every combination of its three lists.

    Returns
    -------
    Robustness
    """
    grid = dict(PERTURBATIONS, **(perturbations or {}))
    axis = axis_parameters(config, axis)['axis']
    cases = []
    for ts in grid['time_constant_scale']:
        for gs in grid['gain_scale']:
            for delay in grid['extra_delay_s']:
                loop = sampled_loop(config, controller, axis, ts, gs, delay)
                poles = control.feedback(loop, 1).poles()
                cases.append({'time_constant_scale': ts, 'gain_scale': gs,
                              'extra_delay_s': delay, 'margins': StabilityMargins.of(loop),
                              'pole_radius': float(np.max(np.abs(poles)))})
    nominal = StabilityMargins.of(sampled_loop(config, controller, axis))
    return Robustness(controller, axis, nominal, cases)


def check_sweep(config, measured, gain_tolerance_db=GAIN_TOLERANCE_DB,
                phase_tolerance_deg=PHASE_TOLERANCE_DEG):
    """Compare a measured response with the block-diagram closed loop, point by point.

    Each point is compared with the closed loop of the axis it was measured on
    (``measured.axes``): the drives' time constants differ per axis.

    Returns
    -------
    SweepCheck
    """
    w = np.asarray(measured.frequencies_rad_s, dtype=float)
    analytic = np.zeros(w.size, dtype=complex)
    for axis in sorted(set(measured.axes)):
        idx = [j for j, a in enumerate(measured.axes) if a == axis]
        analytic[idx] = _response(closed_loop_velocity(config, measured.controller, axis),
                                  w[idx])
    ratio = np.asarray(measured.response) / analytic
    return SweepCheck(measured, FrequencyResponse(measured.controller, w, tuple(measured.axes),
                                                  analytic),
                      20.0 * np.log10(np.abs(ratio)), np.degrees(np.angle(ratio)),
                      float(gain_tolerance_db), float(phase_tolerance_deg))
