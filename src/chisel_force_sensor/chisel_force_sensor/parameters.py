"""Parameters of the force sensor node (one description for node and simulator)."""

from chisel_common.params import ParamSpec, ParameterError, graph_parameters

from .netft import RDT_PORT, Calibration, NetFTClient, check_address
from .sensor_model import SensorModel

__all__ = ['FORCE_SENSOR_PARAMETERS', 'SENSOR_MODEL_PARAMETERS', 'NETFT_PARAMETERS',
           'make_sensor_model', 'make_netft_client']

_ZEROS = (0.0,) * 6

#: The sensor's own dynamics (docs/design.md, "The force sensor model"); every
#: effect off by default: the ideal sensor of the paper.
SENSOR_MODEL_PARAMETERS = (
    ParamSpec('bias', _ZEROS, 'Constant offset per component fx fy fz [N], tx ty tz [N m];'
              ' 0 = none.', min=-1000.0, max=1000.0, read_only=True),
    ParamSpec('drift_per_s', _ZEROS,
              'Linear drift rate per component fx fy fz [N/s], tx ty tz [N m/s], counted from'
              ' the first sample; 0 = none.', min=-10.0, max=10.0, read_only=True),
    ParamSpec('bandwidth.enabled', False,
              "The sensor's resonance: a second-order low pass per component (exact ZOH);"
              ' false = infinite bandwidth.', read_only=True),
    ParamSpec('bandwidth.natural_frequency_hz', (1500.0,) * 6,
              'Resonance per component fx fy fz tx ty tz [Hz] (an assumption, docs/design.md).',
              min=0.0, min_exclusive=True, max=100000.0, read_only=True),
    ParamSpec('bandwidth.damping_ratio', (0.05,) * 6,
              'Damping ratio of the resonance per component (an assumption).',
              min=0.0, min_exclusive=True, max=10.0, read_only=True),
    ParamSpec('inertial_mass_kg', 0.0,
              'Chisel mass between the measuring plane and the hand [kg]: the sensor reads the'
              " hand's force minus its m a (a: the drive's mean acceleration over the last"
              ' period); 0 = none.', min=0.0, max=10.0, read_only=True),
    ParamSpec('inertial_inertia_kg_m2', 0.0,
              'Its inertia about phi_y, phi_z [kg m^2] (axes: 5): ty, tz read minus J alpha;'
              ' 0 = none.', min=0.0, max=1.0, read_only=True),
    ParamSpec('tare.window_samples', 200,
              'Zeroing (service ~/zero): average the reading over this many samples at rest.',
              min=1, max=100000, read_only=True),
    ParamSpec('tare.max_speed_m_s', 0.001,
              'Zeroing refuses if a translation moved faster than this in the window [m/s].',
              min=0.0, max=1.0, read_only=True),
    ParamSpec('tare.max_rate_rad_s', 0.01,
              'Zeroing refuses if a rotation turned faster than this in the window [rad/s].',
              min=0.0, max=10.0, read_only=True),
)

#: A real ATI Net F/T (``source: netft``; docs/design.md, "The Net F/T source").
NETFT_PARAMETERS = (
    ParamSpec('netft.address', '192.168.1.1',
              "source: netft: the sensor's IPv4 address (ATI's factory default).",
              read_only=True),
    ParamSpec('netft.port', RDT_PORT, "source: netft: the sensor's RDT UDP port.",
              min=1, max=65535, read_only=True),
    ParamSpec('netft.counts_per_force', 1e6,
              "source: netft: counts per N of the sensor's calibration (its web page or"
              ' netftapi2.xml, cfgcpf).', min=0.0, min_exclusive=True, max=1e12,
              read_only=True),
    ParamSpec('netft.counts_per_torque', 1e6,
              "source: netft: counts per N m of the sensor's calibration (cfgcpt).",
              min=0.0, min_exclusive=True, max=1e12, read_only=True),
    ParamSpec('netft.status_mask', 0xFFFFFFFF,
              'source: netft: a record whose status word has one of these bits set is'
              ' rejected (0: use every record; the word is on /diagnostics either way).',
              min=0, max=0xFFFFFFFF, read_only=True),
    ParamSpec('netft.answer_timeout_s', 1.0,
              'source: netft: with no record for this long the node says so (one line naming'
              ' the address) and sends the start request again [s].',
              min=0.0, min_exclusive=True, max=60.0, read_only=True),
    ParamSpec('watchdog.timeout_s', 0.003,
              'source: netft: a record received longer ago than this is not published [s];'
              " the controller's watchdog.timeout_s, which the file sets to the same value.",
              min=0.0, min_exclusive=True, max=1.0),
)

FORCE_SENSOR_PARAMETERS = (
    *graph_parameters(
        'Sample period [s].',
        'realtime: sample on a wall-clock timer; lockstep: publish sample k when the'
        ' drive clock reaches step k - lookahead_samples.'),
    ParamSpec('source', 'scenario',
              'scenario: the scripted operator of scenario_file; bag: the wrench recorded in'
              ' bag_path (operator replay); netft: an ATI Net F/T over UDP (RDT, realtime'
              ' only; docs/design.md, "The Net F/T source").',
              choices=('scenario', 'bag', 'netft'), read_only=True),
    ParamSpec('scenario_file', 'config/scenarios/default.yaml',
              'Operator scenario (YAML): relative to the working directory, else (config/...)'
              ' in share/chisel_bringup of the ament index.', read_only=True),
    ParamSpec('bag_path', '', 'Bag to replay the operator force from (source: bag).',
              read_only=True),
    ParamSpec('bag_topic', '/chisel/force_sensor/wrench',
              'Wrench topic in bag_path to replay.', read_only=True),
    ParamSpec('frame_id', 'force_sensor', 'Frame of the published wrench.', read_only=True),
    ParamSpec('lookahead_samples', 2,
              'Lockstep mode: how many samples the sensor may publish ahead of the clock; a'
              ' scripted sample depends on k alone.', min=0, max=1000, read_only=True),
    ParamSpec('start_delay_s', 0.0,
              'Realtime mode: wait this long after start before sampling [s].',
              min=0.0, max=60.0, read_only=True),
    *SENSOR_MODEL_PARAMETERS,
    *NETFT_PARAMETERS,
)


def make_sensor_model(params):
    """Build the :class:`SensorModel` from resolved parameters (every effect off by default).

    Raises
    ------
    ParameterError
        If the core rejects the combination.
    """
    try:
        return SensorModel(
            params['control_period_s'], bias=params['bias'], drift_per_s=params['drift_per_s'],
            natural_frequency_hz=(params['bandwidth.natural_frequency_hz']
                                  if params['bandwidth.enabled'] else None),
            damping_ratio=params['bandwidth.damping_ratio'],
            inertial_mass_kg=params['inertial_mass_kg'],
            inertial_inertia_kg_m2=params['inertial_inertia_kg_m2'],
            tare_history_samples=params['tare.window_samples'],
            tare_max_speed_m_s=params['tare.max_speed_m_s'],
            tare_max_rate_rad_s=params['tare.max_rate_rad_s'])
    except ValueError as exc:
        raise ParameterError(f'force_sensor: {exc}') from None


def make_netft_client(params):
    """Build the :class:`~chisel_force_sensor.netft.NetFTClient` of ``source: netft``.

    Raises
    ------
    ParameterError
        One line naming the parameter (the address not an IPv4 address).
    OSError
        If the socket cannot be made.
    """
    try:
        check_address(params['netft.address'])
    except ValueError as exc:
        raise ParameterError(f"force_sensor: parameter 'netft.address': {exc}") from None
    calibration = Calibration(params['netft.counts_per_force'], params['netft.counts_per_torque'])
    return NetFTClient(params['netft.address'], params['netft.port'], calibration,
                       max_age_s=params['watchdog.timeout_s'],
                       status_mask=params['netft.status_mask'])
