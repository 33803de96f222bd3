"""Parameters of the admittance controller node (one description for node and simulator)."""

from chisel_common.params import ParamSpec, ParameterError, graph_parameters

from .admittance_law import CONTROLLERS, AdmittanceLaw
from .drive_inverse import DriveInverse
from .phase_lead import PhaseLead

__all__ = ['ADMITTANCE_PARAMETERS', 'make_admittance_law']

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
    ParamSpec('phase_lead.gain_per_s', 3.0, 'Phase lead gain k [1/s] (paper Eq 18).',
              min=0.0, min_exclusive=True, max=1000.0),
    ParamSpec('phase_lead.alpha', 1.46, 'Phase lead alpha (> 1) (paper Eq 18).',
              min=1.0, min_exclusive=True, max=100.0),
    ParamSpec('phase_lead.time_constant_s', 0.42, 'Phase lead T [s] (paper Eq 18).',
              min=0.0, min_exclusive=True, max=100.0),
    ParamSpec('model_following.gain_per_s', 30.0,
              'Model following: phase lead gain k [1/s] (the form of Eq 18).',
              min=0.0, min_exclusive=True, max=1000.0),
    ParamSpec('model_following.alpha', 1.46, 'Model following: phase lead alpha (> 1).',
              min=1.0, min_exclusive=True, max=100.0),
    ParamSpec('model_following.time_constant_s', 0.42, 'Model following: phase lead T [s].',
              min=0.0, min_exclusive=True, max=100.0),
    ParamSpec('model_following.drive_time_constant_s', (0.00493, 0.00491, 0.00576),
              'Model following: the drive time constant T_m per axis x, y, z its inverse'
              ' assumes [s] (paper Eq 8).', min=0.0, min_exclusive=True, max=1.0),
    ParamSpec('model_following.drive_gain', (1.0, 1.0, 1.0),
              'Model following: the drive gain K_m per axis its inverse assumes (Eq 8).',
              min=0.0, min_exclusive=True, max=100.0),
    ParamSpec('velocity_limit_m_s', 0.76, 'Command limit [m/s] (device maximum 0.76).',
              min=0.0, min_exclusive=True, max=0.76),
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
    """Build an :class:`AdmittanceLaw` from resolved parameters."""
    try:
        lead = PhaseLead(params['phase_lead.gain_per_s'], params['phase_lead.alpha'],
                         params['phase_lead.time_constant_s'], params['control_period_s'])
        dt = params['control_period_s']
        mf_lead = PhaseLead(params['model_following.gain_per_s'],
                            params['model_following.alpha'],
                            params['model_following.time_constant_s'], dt)
        inverse = DriveInverse(params['model_following.drive_time_constant_s'],
                               params['model_following.drive_gain'], dt)
        return AdmittanceLaw(lead, params['controller'], params['velocity_limit_m_s'],
                             params['switch_ramp_s'], model_following=(mf_lead, inverse))
    except ValueError as exc:
        raise ParameterError(f'admittance: {exc}') from None
