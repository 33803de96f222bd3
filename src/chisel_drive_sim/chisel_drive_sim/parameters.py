"""Parameters of the drive simulator node (one description for node and simulator)."""

from chisel_common.params import ParamSpec, ParameterError, graph_parameters

from .drive import Drive

__all__ = ['DRIVE_PARAMETERS', 'make_drive']

DRIVE_PARAMETERS = (
    *graph_parameters(
        'Control period [s]; the drive steps once per period.',
        'realtime: step on a wall-clock timer; lockstep: step when the command of the'
        ' current cycle has arrived and publish /clock.'),
    ParamSpec('time_constant_s', (0.00493, 0.00491, 0.00576),
              'Drive time constant T_m per axis x, y, z [s] (paper Eq 8).', min=0.0,
              min_exclusive=True, max=1.0),
    ParamSpec('gain', (1.0, 1.0, 1.0), 'Drive gain K_m per axis x, y, z (paper Eq 8).',
              min=0.0, min_exclusive=True, max=10.0),
    ParamSpec('velocity_limit_m_s', 0.76, 'Largest velocity command the drive accepts [m/s].',
              min=0.0, min_exclusive=True, max=0.76),
    ParamSpec('travel_min_m', (-0.145, -0.145, -0.145), 'Lower hard stop per axis [m].',
              min=-0.29, max=0.29, read_only=True),
    ParamSpec('travel_max_m', (0.145, 0.145, 0.145), 'Upper hard stop per axis [m].',
              min=-0.29, max=0.29, read_only=True),
    ParamSpec('initial_position_m', (0.0, -0.02, 0.0),
              'Position at start per axis [m]; the tissue entry is at 0 on the chiseling axis.',
              min=-0.29, max=0.29, read_only=True),
    # The rotations phi_y, phi_z (axes: 5; docs/design.md, "Five axes"): the
    # paper gives no rotational drive, these time constants are assumptions.
    ParamSpec('rotation.time_constant_s', (0.005, 0.005),
              'Rotational drive time constant T_m per axis phi_y, phi_z [s] (Eq 8 form;'
              ' assumed).', min=0.0, min_exclusive=True, max=1.0),
    ParamSpec('rotation.gain', (1.0, 1.0), 'Rotational drive gain K_m per axis (Eq 8 form).',
              min=0.0, min_exclusive=True, max=10.0),
    ParamSpec('rotation.velocity_limit_rad_s', 20.61,
              'Largest angular velocity command [rad/s] (device maximum 1181 deg/s).',
              min=0.0, min_exclusive=True, max=20.62),
    ParamSpec('rotation.travel_rad', 1.134464,
              'Rotation hard stops at +-this per axis [rad] (65 deg).', min=0.0,
              min_exclusive=True, max=1.5, read_only=True),
    ParamSpec('command_timeout_s', 0.003,
              'Realtime mode: if no command arrives for this long, the drive applies zero and'
              ' decelerates to rest on its own [s].', min=0.0, min_exclusive=True, max=1.0),
    ParamSpec('max_steps', 0,
              'Lockstep mode: stop the clock after this many steps (0 = run until stopped).',
              min=0, max=10**9),
)


def make_drive(params):
    """Build a :class:`Drive` from resolved parameters.

    Raises
    ------
    ParameterError
        If the combination is inconsistent (travel or initial position).
    """
    try:
        if params['axes'] == 3:
            return Drive(params['time_constant_s'], params['gain'], params['control_period_s'],
                         params['velocity_limit_m_s'], params['travel_min_m'],
                         params['travel_max_m'], params['initial_position_m'])
        # Five axes: the rotations after the translations, at rest at 0 rad.
        stop, rot = params['rotation.travel_rad'], len(params['rotation.time_constant_s'])
        return Drive(params['time_constant_s'] + params['rotation.time_constant_s'],
                     params['gain'] + params['rotation.gain'], params['control_period_s'],
                     (params['velocity_limit_m_s'],) * len(params['time_constant_s'])
                     + (params['rotation.velocity_limit_rad_s'],) * rot,
                     params['travel_min_m'] + (-stop,) * rot,
                     params['travel_max_m'] + (stop,) * rot,
                     params['initial_position_m'] + (0.0,) * rot)
    except ValueError as exc:
        raise ParameterError(f'drive_sim: {exc}') from None
