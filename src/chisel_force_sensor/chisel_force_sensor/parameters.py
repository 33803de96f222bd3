"""Parameters of the force sensor node (one description for node and simulator)."""

from chisel_common.params import ParamSpec, graph_parameters

__all__ = ['FORCE_SENSOR_PARAMETERS']

FORCE_SENSOR_PARAMETERS = (
    *graph_parameters(
        'Sample period [s].',
        'realtime: sample on a wall-clock timer; lockstep: publish sample k when the'
        ' drive clock reaches step k - lookahead_samples.'),
    ParamSpec('source', 'scenario',
              'scenario: the scripted operator of scenario_file; bag: the wrench recorded in'
              ' bag_path (operator replay).', choices=('scenario', 'bag'), read_only=True),
    ParamSpec('scenario_file', 'config/scenarios/default.yaml',
              'Operator scenario (YAML), relative to the working directory.', read_only=True),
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
)
