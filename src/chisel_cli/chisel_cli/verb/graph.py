"""``chisel graph``: the four nodes and the recorder as processes, written to a bag."""

from chisel_analysis.report import format_analysis, format_comparisons
from chisel_analysis.timing import format_timing
from chisel_bringup.graph import SHAPES
from chisel_bringup.live import DEFAULT_PORT, port_in_use

from ..graph_runs import add_netns_arguments, run_and_summarize, two_hosts
from ..options import (DEFAULT_SCENARIO, UserError, add_axes_argument, add_config_argument,
                       add_device_argument,
                       add_controller_argument, add_scenario_argument, expand_controllers,
                       require_empty_dir)

HELP = ('run the four nodes and the recorder (one container'
        ' process, or one process each), write a bag, print the summary')


def add_arguments(parser):
    """Add the flags of ``chisel graph``."""
    add_config_argument(parser, help=None)
    add_device_argument(parser)
    add_scenario_argument(parser, DEFAULT_SCENARIO, help=None)
    parser.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    add_controller_argument(parser, 'two_dof', help=None)
    parser.add_argument('--out', default='out/graph',
                        help='run directory (bag/, logs/); with --controller both, one per'
                        ' controller')
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help='run only S seconds of the scenario')
    parser.add_argument('--force-bag', default=None, metavar='BAG',
                        help="operator replay: the sensor publishes this bag's recorded wrench")
    parser.add_argument('--shape', choices=SHAPES, default='container',
                        help='one container process for the graph, or one process per node'
                        ' (default %(default)s)')
    add_axes_argument(parser)
    add_netns_arguments(parser)
    add_live_arguments(parser)


def add_live_arguments(parser):
    """Add ``--live`` and ``--live-port``: the live view (docs/design.md, "Live view")."""
    parser.add_argument('--live', action='store_true',
                        help='serve the topics to Foxglove while the graph runs (a'
                        ' foxglove_bridge beside the recorder; Foxglove app: open connection'
                        ' ws://localhost:PORT, import share/chisel_bringup/foxglove/'
                        'chisel_layout.json)')
    parser.add_argument('--live-port', type=int, default=DEFAULT_PORT, metavar='PORT',
                        help='with --live: the WebSocket port (default %(default)s)')


def live_port(args):
    """Return the run's live-view port (``--live``) or ``None``; a taken port is a UserError."""
    if not args.live:
        return None
    if not 1 <= args.live_port <= 65535:
        raise UserError(f'--live-port: must be in [1, 65535], got {args.live_port}')
    reason = port_in_use(args.live_port)
    if reason is not None:
        raise UserError(f'--live-port: {reason}')
    print(f'live view: ws://localhost:{args.live_port} (Foxglove app: Open connection >'
          ' Foxglove WebSocket)', flush=True)
    return args.live_port


def _format_link(link, netns):
    a, b = netns.SIDES
    return (f'two hosts: {link[a].tx_bytes} bytes ({link[a].tx_packets} packets) operator ->'
            f' device, {link[b].tx_bytes} bytes ({link[b].tx_packets} packets) device ->'
            f' operator over the veth ({netns.links[a]} {netns.addresses[a]} <->'
            f' {netns.links[b]} {netns.addresses[b]})')


def main(args):
    """Run the graph on a scenario with one, the paper's two or all three controllers."""
    controllers = expand_controllers(args.controller)
    out = require_empty_dir(args.out)
    port = live_port(args)
    analyses = {}
    with two_hosts(args) as netns:
        for controller in controllers:
            run_dir = out / controller if len(controllers) > 1 else out
            result, analysis, timing = run_and_summarize(
                args.config, args.scenario, controller, args.mode, run_dir, args.duration,
                args.force_bag, shape=args.shape, netns=netns, axes=args.axes,
                device=args.device, live_port=port)
            analyses[controller] = analysis
            print(f'== chisel graph --mode {args.mode} --controller {controller}: bag'
                  f' {result.bag_dir}')
            if result.link:
                print(_format_link(result.link, netns))
            print(f'wall {result.wall_time_s:.2f} s (stepping {result.run_time_s:.2f} s,'
                  f' {result.num_samples / max(result.run_time_s, 1e-9):.0f} cycles/s),'
                  f' {result.num_samples} cycles; CPU s: '
                  + ', '.join(f'{n} {c:.2f}' for n, c in result.cpu_s.items()
                              if c is not None))
            print(format_analysis(analysis), flush=True)
            print(format_timing(timing), flush=True)
    for other in controllers[1:] if controllers[0] == 'conventional' else ():
        print(f'== comparison: {other} / conventional')
        print(format_comparisons(analyses['conventional'], analyses[other]))
    return 0
