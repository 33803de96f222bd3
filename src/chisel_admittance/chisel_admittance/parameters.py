"""Parameters of the admittance controller node (one description for node and simulator)."""

from chisel_common.params import ParamSpec, ParameterError, graph_parameters

from .admittance_law import CONTROLLERS, AdmittanceLaw
from .drive_inverse import DriveInverse
from .phase_lead import PhaseLead
from .stacked_law import StackedLaw

__all__ = ['ADMITTANCE_PARAMETERS', 'make_admittance_law']


def _phase_lead(prefix, who, note):
    """Return the specs of a phase lead's ``k``, ``alpha``, ``T`` (Eq 18), the paper's values."""
    return (
        ParamSpec(f'{prefix}phase_lead.gain_per_s', 3.0, f'{who} gain k [1/s]{note}.',
                  min=0.0, min_exclusive=True, max=1000.0),
        ParamSpec(f'{prefix}phase_lead.alpha', 1.46, f'{who} alpha (> 1).',
                  min=1.0, min_exclusive=True, max=100.0),
        ParamSpec(f'{prefix}phase_lead.time_constant_s', 0.42, f'{who} T [s].',
                  min=0.0, min_exclusive=True, max=100.0),
    )


def _drive_model(prefix, who, time_constants_s, axes):
    """Return the specs of the drive ``T_m``, ``K_m`` the model-following inverse assumes."""
    return (
        ParamSpec(f'{prefix}model_following.drive_time_constant_s', time_constants_s,
                  f'{who}: the drive time constant T_m per axis {axes} its inverse assumes'
                  ' [s] (paper Eq 8).', min=0.0, min_exclusive=True, max=1.0),
        ParamSpec(f'{prefix}model_following.drive_gain', (1.0,) * len(time_constants_s),
                  f'{who}: the drive gain K_m per axis {axes} its inverse assumes (Eq 8).',
                  min=0.0, min_exclusive=True, max=100.0),
    )


ADMITTANCE_PARAMETERS = (
    *graph_parameters(
        'Control period [s].',
        'realtime: compute on each model output with the latest drive state; lockstep:'
        ' compute step k once reference, feedforward and joint state k are in.'),
    ParamSpec('controller', 'two_dof',
              'two_dof: feed-forward on the modified model plus phase-lead feedback (Fig 12);'
              ' conventional: the proper model on the filtered force (Fig 2);'
              ' model_following: the drive inverse of the reference velocity plus a'
              ' phase lead of higher gain (docs/design.md).',
              choices=CONTROLLERS),
    *_phase_lead('', 'Phase lead', ' (paper Eq 18)'),
    ParamSpec('model_following.gain_per_s', 30.0,
              'Model following: phase lead gain k [1/s] (the form of Eq 18).',
              min=0.0, min_exclusive=True, max=1000.0),
    ParamSpec('model_following.alpha', 1.46, 'Model following: phase lead alpha (> 1).',
              min=1.0, min_exclusive=True, max=100.0),
    ParamSpec('model_following.time_constant_s', 0.42, 'Model following: phase lead T [s].',
              min=0.0, min_exclusive=True, max=100.0),
    ParamSpec('model_following.integral_per_s', 2.0,
              'Model following: integral action C_mf += k w_i / s, the corner w_i [1/s]'
              ' (0: none; every group, docs/design.md).', min=0.0, max=100.0),
    ParamSpec('model_following.integral_speed_m_s', 0.005,
              'Model following: the integral grows only while the reference moves slower'
              ' than this [m/s] (the static offset, not a moving lag).', min=0.0, max=1.0),
    *_drive_model('', 'Model following', (0.00493, 0.00491, 0.00576), 'x, y, z'),
    ParamSpec('velocity_limit_m_s', 0.76, 'Command limit [m/s] (device maximum 0.76).',
              min=0.0, min_exclusive=True, max=0.76),
    # The rotations phi_y, phi_z (axes: 5; docs/design.md, "Five axes"): the
    # same laws, designed for the rotational drive.
    *_phase_lead('rotation.', 'Rotations: phase lead',
                 ' (angle error [rad] to rate [rad/s])'),
    ParamSpec('rotation.model_following.gain_per_s', 30.0,
              'Rotations, model following: phase lead gain k [1/s].',
              min=0.0, min_exclusive=True, max=1000.0),
    ParamSpec('rotation.model_following.integral_speed_rad_s', 0.1,
              'Rotations, model following: the integral grows only while the reference'
              ' turns slower than this [rad/s].', min=0.0, max=20.62),
    *_drive_model('rotation.', 'Rotations, model following', (0.005, 0.005), 'phi_y, phi_z'),
    ParamSpec('rotation.velocity_limit_rad_s', 20.61,
              'Rotations: command limit [rad/s] (device maximum 1181 deg/s).',
              min=0.0, min_exclusive=True, max=20.62),
    ParamSpec('switch_ramp_s', 0.05, 'Blend time when the controller is switched live [s].',
              min=0.0, max=10.0),
    ParamSpec('engage_ramp_s', 0.1,
              'Realtime mode: after start-up or a watchdog trip the command fades in over'
              ' this time [s] (0: at once).', min=0.0, max=10.0),
    ParamSpec('disengage_after_s', 0.05,
              'Realtime mode: while the drive reports itself halted for longer than this the'
              ' command is zero, and fades in once the drive follows again [s].',
              min=0.0, max=10.0),
    ParamSpec('watchdog.timeout_s', 0.003,
              'Realtime mode: if the wrench, model outputs or drive state are older than'
              ' this, the command is zero [s].', min=0.0, min_exclusive=True, max=1.0),
)


def make_admittance_law(params):
    """Build the law from resolved parameters.

    Returns an :class:`AdmittanceLaw` of x, y, z; with ``axes: 5`` a
    :class:`StackedLaw` of that and the rotations' law.
    """
    try:
        law = _law(params, '', 'velocity_limit_m_s', 'model_following.integral_speed_m_s', 3)
        if params['axes'] == 3:
            return law
        rotation = _law(params, 'rotation.', 'rotation.velocity_limit_rad_s',
                        'rotation.model_following.integral_speed_rad_s', 2)
        return StackedLaw((law, rotation))
    except ValueError as exc:
        raise ParameterError(f'admittance: {exc}') from None


def _law(params, prefix, limit, speed, num_axes):
    # The model-following lead of every group has the form of Eq 18 with the
    # translations' alpha, T and integral corner; its gain is per group.
    dt = params['control_period_s']
    lead = PhaseLead(params[f'{prefix}phase_lead.gain_per_s'],
                     params[f'{prefix}phase_lead.alpha'],
                     params[f'{prefix}phase_lead.time_constant_s'], dt, num_axes)
    mf_lead = PhaseLead(params[f'{prefix}model_following.gain_per_s'],
                        params['model_following.alpha'],
                        params['model_following.time_constant_s'], dt, num_axes,
                        params['model_following.integral_per_s'])
    inverse = DriveInverse(params[f'{prefix}model_following.drive_time_constant_s'],
                           params[f'{prefix}model_following.drive_gain'], dt, num_axes)
    return AdmittanceLaw(lead, params['controller'], params[limit], params['switch_ramp_s'],
                         model_following=(mf_lead, inverse), integral_speed=params[speed])
