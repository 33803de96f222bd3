"""Parameters of the drive simulator node (one description for node and simulator)."""

from chisel_common.params import ParamSpec, ParameterError, graph_parameters

from .drive import Drive, DriveImperfections

__all__ = ['DRIVE_PARAMETERS', 'make_drive', 'reads_force']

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
    # A real drive's imperfections, every one off by default (docs/design.md,
    # "The device model: delay, friction, quantization, limits"). Properties
    # of the hardware, so read-only on a running node.
    ParamSpec('delay.command_s', 0.0,
              'Transport delay of the command into the drive, any value, not only whole'
              ' periods [s].', min=0.0, max=0.005, read_only=True),
    ParamSpec('delay.measurement_s', 0.0,
              'Delay of the measured state out of the drive: it reports its state at'
              ' t - this [s].', min=0.0, max=0.005, read_only=True),
    ParamSpec('friction.coulomb_m_s', (0.0, 0.0, 0.0),
              'Coulomb friction per axis as a velocity disturbance of the servo,'
              ' d = -this tanh(v / friction.smoothing_m_s) [m/s].', min=0.0, max=0.76,
              read_only=True),
    ParamSpec('friction.smoothing_m_s', 0.005,
              'v_s of the tanh that takes the Coulomb friction smoothly through zero [m/s].',
              min=0.0, min_exclusive=True, max=0.1, read_only=True),
    ParamSpec('friction.viscous', (0.0, 0.0, 0.0),
              'Viscous friction per axis, the fraction of the velocity fed back,'
              ' d = -this v (dimensionless).', min=0.0, max=1.0, read_only=True),
    ParamSpec('friction.ripple_m_s', (0.0, 0.0, 0.0),
              'Ball-screw ripple per axis: the Coulomb level varies by this along the lead,'
              ' friction.coulomb_m_s + this sin(2 pi x / friction.ripple_period_m); at most'
              ' friction.coulomb_m_s [m/s].', min=0.0, max=0.76, read_only=True),
    ParamSpec('friction.ripple_period_m', (0.005, 0.005, 0.005),
              'Period of the screw ripple per axis (the lead) [m].', min=0.0,
              min_exclusive=True, max=0.29, read_only=True),
    ParamSpec('servo_compliance_m_s_per_n', (0.0, 0.0, 0.0),
              "Finite servo stiffness per axis: the operator's force F adds d = this F"
              ' [(m/s)/N].', min=0.0, max=0.01, read_only=True),
    ParamSpec('encoder.resolution_m', 0.0,
              'Encoder increment of the translations; the reported position is the nearest'
              ' multiple, the velocity the backward difference over one period (0 = exact)'
              ' [m].', min=0.0, max=0.001, read_only=True),
    ParamSpec('encoder.resolution_rad', 0.0,
              'Encoder increment of the rotations, as encoder.resolution_m (0 = exact) [rad].',
              min=0.0, max=0.01, read_only=True),
    ParamSpec('acceleration_limit_m_s2', (0.0, 0.0, 0.0),
              'Servo acceleration (current) limit per axis, |dv/dt| <= this (0 = none)'
              ' [m/s^2].', min=0.0, max=10000.0, read_only=True),
    ParamSpec('rotation.friction.coulomb_rad_s', (0.0, 0.0),
              'Coulomb friction per rotation, as friction.coulomb_m_s [rad/s].', min=0.0,
              max=20.61, read_only=True),
    ParamSpec('rotation.friction.smoothing_rad_s', 0.05,
              "v_s of the rotations' Coulomb tanh [rad/s].", min=0.0, min_exclusive=True,
              max=1.0, read_only=True),
    ParamSpec('rotation.friction.viscous', (0.0, 0.0),
              'Viscous friction per rotation, as friction.viscous (dimensionless).', min=0.0,
              max=1.0, read_only=True),
    ParamSpec('rotation.servo_compliance_rad_s_per_nm', (0.0, 0.0),
              "Servo compliance per rotation: the operator's torque adds d = this torque"
              ' [(rad/s)/(N m)].', min=0.0, max=1.0, read_only=True),
    ParamSpec('rotation.acceleration_limit_rad_s2', (0.0, 0.0),
              'Acceleration (current) limit per rotation (0 = none) [rad/s^2].', min=0.0,
              max=100000.0, read_only=True),
    ParamSpec('command_timeout_s', 0.003,
              'Realtime mode: if no command arrives for this long, the drive applies zero and'
              ' decelerates to rest on its own; a command whose stamp is older than this is'
              ' refused [s].', min=0.0, min_exclusive=True, max=1.0),
    ParamSpec('max_steps', 0,
              'Lockstep mode: stop the clock after this many steps (0 = run until stopped).',
              min=0, max=10**9),
)


def make_drive(params):
    """Build a :class:`Drive` from resolved parameters, with its imperfections.

    Raises
    ------
    ParameterError
        If the combination is inconsistent (travel or initial position).
    """
    try:
        imperfections = _imperfections(params)
        if params['axes'] == 3:
            return Drive(params['time_constant_s'], params['gain'], params['control_period_s'],
                         params['velocity_limit_m_s'], params['travel_min_m'],
                         params['travel_max_m'], params['initial_position_m'],
                         imperfections)
        # Five axes: the rotations after the translations, at rest at 0 rad.
        stop, rot = params['rotation.travel_rad'], len(params['rotation.time_constant_s'])
        return Drive(params['time_constant_s'] + params['rotation.time_constant_s'],
                     params['gain'] + params['rotation.gain'], params['control_period_s'],
                     (params['velocity_limit_m_s'],) * len(params['time_constant_s'])
                     + (params['rotation.velocity_limit_rad_s'],) * rot,
                     params['travel_min_m'] + (-stop,) * rot,
                     params['travel_max_m'] + (stop,) * rot,
                     params['initial_position_m'] + (0.0,) * rot, imperfections)
    except ValueError as exc:
        raise ParameterError(f'drive_sim: {exc}') from None


def reads_force(params):
    """Return True when the drive needs the operator's force: a compliant servo (``d = c F``).

    Decided on the axes the drive has (a rotation's compliance counts with
    ``axes: 5`` only), so the drive node and the graph's start barrier agree.
    """
    return any(_imperfections(params).compliance_m_s_per_n)


def _imperfections(params):
    """Return the drive's :class:`DriveImperfections`, rotations after translations."""
    n = len(params['time_constant_s'])
    rot = len(params['rotation.time_constant_s']) if params['axes'] == 5 else 0

    def per_axis(translation, rotation):
        return tuple(translation if isinstance(translation, tuple) else (translation,) * n) \
            + tuple(rotation if isinstance(rotation, tuple) else (rotation,) * rot)[:rot]

    return DriveImperfections(
        command_delay_s=params['delay.command_s'],
        measurement_delay_s=params['delay.measurement_s'],
        coulomb_m_s=per_axis(params['friction.coulomb_m_s'],
                             params['rotation.friction.coulomb_rad_s']),
        coulomb_smoothing_m_s=per_axis(params['friction.smoothing_m_s'],
                                       params['rotation.friction.smoothing_rad_s']),
        viscous=per_axis(params['friction.viscous'], params['rotation.friction.viscous']),
        # The rotations are not screws: no ripple (any period > 0 will do).
        ripple_m_s=per_axis(params['friction.ripple_m_s'], 0.0),
        ripple_period_m=per_axis(params['friction.ripple_period_m'], 1.0),
        compliance_m_s_per_n=per_axis(params['servo_compliance_m_s_per_n'],
                                      params['rotation.servo_compliance_rad_s_per_nm']),
        encoder_resolution_m=per_axis(params['encoder.resolution_m'],
                                      params['encoder.resolution_rad']),
        acceleration_limit_m_s2=per_axis(params['acceleration_limit_m_s2'],
                                         params['rotation.acceleration_limit_rad_s2']))
