"""The ``container`` executable: the graph's nodes in one process under one executor.

``ros2 run chisel_bringup container --ros-args --params-file config/chisel.yaml``
runs the four nodes of the graph (and, with ``--nodes ...,recorder``, the
recorder; with ``...,foxglove_bridge``, the live view) as a ROS 2 component
container does: the same node classes, names, parameters and topics as the
separate executables, one process, one ``EventsExecutor``. In realtime mode
the executor's thread runs under SCHED_FIFO with memory locked where the OS
permits (one log line says what was set; ``CHISEL_RT_PRIORITY=0`` turns it off).

Why (docs/graph.md, "Deployment shapes"): on two cores each 1 kHz link between
processes costs about a third of a core before any computation. In one process
the links between the composed nodes go past DDS, in realtime and in lock-step
(``chisel_common.intra_process.IntraProcess``, docs/graph.md "Intra-process delivery").
"""

import argparse
import sys

__all__ = ['NODE_NAMES', 'node_classes', 'main']

#: Nodes the container can hold, in construction order (the recorder and the
#: live view's bridge first, so they are matched before data flows; the drive
#: last, it starts the clock).
NODE_NAMES = ('recorder', 'foxglove_bridge', 'virtual_model', 'admittance', 'force_sensor',
              'drive_sim')

#: What the container runs by default: the four nodes of the graph.
DEFAULT_NODES = ('virtual_model', 'admittance', 'force_sensor', 'drive_sim')


def node_classes():
    """Return ``{node name: node class}`` (imports rclpy and the node packages)."""
    from chisel_admittance.admittance_node import AdmittanceNode
    from chisel_drive_sim.drive_sim_node import DriveSimNode
    from chisel_force_sensor.force_sensor_node import ForceSensorNode
    from chisel_virtual_model.virtual_model_node import VirtualModelNode

    from chisel_bag.recorder_node import RecorderNode

    from .foxglove_bridge import FoxgloveBridgeNode
    return {'recorder': RecorderNode, 'foxglove_bridge': FoxgloveBridgeNode,
            'virtual_model': VirtualModelNode,
            'admittance': AdmittanceNode, 'force_sensor': ForceSensorNode,
            'drive_sim': DriveSimNode}


def _parse(argv):
    parser = argparse.ArgumentParser(
        prog='container', description='Run the chisel graph nodes in one process.')
    parser.add_argument('--nodes', default=','.join(DEFAULT_NODES),
                        help='comma-separated nodes to compose, from: ' + ', '.join(NODE_NAMES)
                        + ' (default %(default)s)')
    parser.add_argument('--floor', type=float, default=None, metavar='S',
                        help="run the benchmark's floor instead (the bare chain, no"
                        ' computation, chisel_bringup.floor) for S seconds')
    parser.add_argument('--period', type=float, default=0.001, metavar='S',
                        help='control period of the floor (default %(default)s s)')
    parser.add_argument('--intra-process', choices=('on', 'off'), default='on',
                        help='realtime: links between the composed nodes past DDS'
                        ' (default %(default)s; off: every link over DDS, as when the'
                        ' graph spans hosts, docs/graph.md "Intra-process delivery")')
    own, ros_args = argv, []
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        own, ros_args = argv[:i], argv[i:]
    args = parser.parse_args(own)
    names = [n.strip() for n in args.nodes.split(',') if n.strip()]
    unknown = [n for n in names if n not in NODE_NAMES]
    if unknown or not names or len(set(names)) != len(names):
        parser.exit(2, f'container: --nodes: expected distinct names from'
                    f' {", ".join(NODE_NAMES)}, got {args.nodes!r}\n')
    if not 1e-5 <= args.period <= 0.1:
        parser.exit(2, f'container: --period: must be in [1e-05, 0.1] s, got {args.period}\n')
    return ([n for n in NODE_NAMES if n in names], (args.floor, args.period),
            args.intra_process == 'on', ros_args)


def main(argv=None):
    """Run the composed nodes until SIGINT/SIGTERM (or the recorder is done)."""
    from chisel_common.process import run_nodes

    argv = sys.argv[1:] if argv is None else list(argv)
    names, (floor_s, period_s), intra, ros_args = _parse(argv)
    if floor_s is not None:
        from .floor import FLOOR_NODES, floor_factories
        if 'recorder' in names:
            print('container: --floor has no recorder; --nodes: choose from'
                  f' {", ".join(FLOOR_NODES)}', file=sys.stderr)
            return 2
        factories = floor_factories(floor_s, period_s, names)
    else:
        classes = node_classes()
        factories = [classes[n] for n in names]
    # Links between the composed nodes go past DDS in realtime (IntraProcess);
    # run_nodes hands each factory the process's context.
    return run_nodes(factories, args=['container'] + ros_args, name='container',
                     intra_process=names if intra else None)


if __name__ == '__main__':
    raise SystemExit(main())
