"""``chisel bench``: the realtime graph beside its floor, lock-step speed, compute per cycle."""

import json
from pathlib import Path

from chisel_bringup.bench import LiveClientError, format_bench, median_figures, run_bench_once
from chisel_bringup.graph import SHAPES

from ..graph_runs import add_netns_arguments, run_and_summarize, two_hosts
from ..options import (DEFAULT_SCENARIO, UserError, add_axes_argument, add_config_argument,
                       add_device_argument,
                       add_scenario_argument, load_config, require_empty_dir)

HELP = ('timing figures: the realtime graph with the recorder'
        ' beside its floor (the bare chain), then lock-step steps per second, then the'
        ' compute per cycle and the simulator realtime factor, compiled and Python')


def add_arguments(parser):
    """Add the flags of ``chisel bench``."""
    add_config_argument(parser, help=None)
    add_device_argument(parser)
    add_scenario_argument(parser, DEFAULT_SCENARIO, help=None)
    parser.add_argument('--duration', type=float, default=10.0, metavar='S',
                        help='length of each realtime, floor and lock-step run'
                        ' (default %(default)s s)')
    parser.add_argument('--repeat', type=int, default=3, metavar='N',
                        help='runs of each; medians are reported (default %(default)s)')
    parser.add_argument('--load', type=int, default=0, metavar='N',
                        help='N busy background processes during the realtime and floor runs')
    parser.add_argument('--period', type=float, default=None, metavar='S',
                        help="control period (default: the config's); 0.0005 runs at 2 kHz")
    parser.add_argument('--shape', choices=SHAPES, default='container',
                        help='deployment of the realtime graph and of its floor (processes: one'
                        ' process per node, both; default %(default)s)')
    parser.add_argument('--out', default='out/bench')
    parser.add_argument('--json', action='store_true')
    parser.add_argument('--live', action='store_true',
                        help='also the realtime run with the live view (foxglove_bridge) and'
                        ' one client subscribed to every topic: the CPU the bridge adds')
    add_axes_argument(parser)
    add_netns_arguments(parser)


def main(args):
    """Realtime figures beside the floor's, then lock-step speed; medians of ``--repeat``."""
    if args.repeat < 1:
        raise UserError(f'--repeat: must be >= 1, got {args.repeat}')
    if args.load < 0:
        raise UserError(f'--load: must be >= 0, got {args.load}')
    if args.period is not None and not 1e-5 <= args.period <= 0.1:
        raise UserError(f'--period: must be in [1e-05, 0.1] s, got {args.period}')
    for path in (args.config, args.scenario) + ((args.device,) if args.device else ()):
        if not Path(path).is_file():
            raise UserError(f'{path}: no such file')
    if args.live and args.netns:
        raise UserError('--live: not with --netns (the bench client runs on this host)')
    axes = args.axes or load_config(args.config, device=args.device)['drive_sim']['axes']
    out = require_empty_dir(args.out)
    runs = []
    with two_hosts(args) as netns:
        for i in range(args.repeat):
            if not args.json:
                print(f'chisel bench: run {i + 1} of {args.repeat}', flush=True)
            try:
                runs.append(run_bench_once(args.config, args.scenario, out / f'run{i + 1}',
                                           duration_s=args.duration, load=args.load,
                                           period_s=args.period, shape=args.shape,
                                           summarize=run_and_summarize, netns=netns,
                                           axes=axes, device=args.device, live=args.live))
            except LiveClientError as exc:
                raise UserError(str(exc)) from None
    figures = median_figures(runs)
    figures['settings'] = {'duration_s': args.duration, 'repeat': args.repeat,
                           'load': args.load, 'shape': args.shape,
                           'control_period_s': figures['realtime'].get('control_period_s'),
                           'netns': args.netns, 'netem_delay_ms': args.netem_delay,
                           'axes': axes, 'device': args.device, 'live': args.live}
    figures['runs'] = runs
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        print(format_bench(figures))
    return 0
