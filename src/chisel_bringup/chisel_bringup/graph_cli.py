"""``chisel graph`` and ``chisel bench``: the node graph as processes, and its timing."""

import json
import time
from pathlib import Path

from .cli_common import UserError, require_empty_dir

__all__ = ['register']

CONTROLLERS = ('two_dof', 'conventional')


def register(sub):
    """Add ``graph`` and ``bench`` to the ``chisel`` parser's subparsers."""
    p = sub.add_parser('graph', help='run the four nodes and the recorder as processes,'
                       ' write a bag, print the summary')
    p.add_argument('--config', default='config/chisel.yaml')
    p.add_argument('--scenario', default='config/scenarios/default.yaml')
    p.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    p.add_argument('--controller', choices=CONTROLLERS + ('both',), default='two_dof')
    p.add_argument('--out', default='out/graph',
                   help='run directory (bag/, logs/); with --controller both, one per controller')
    p.add_argument('--duration', type=float, default=None, metavar='S',
                   help='run only S seconds of the scenario')
    p.add_argument('--force-bag', default=None, metavar='BAG',
                   help="operator replay: the sensor publishes this bag's recorded wrench")
    p.set_defaults(func=cmd_graph)

    p = sub.add_parser('bench', help='timing figures: realtime graph at the control rate with'
                       ' the recorder, then lock-step steps per second')
    p.add_argument('--config', default='config/chisel.yaml')
    p.add_argument('--scenario', default='config/scenarios/default.yaml')
    p.add_argument('--duration', type=float, default=10.0, metavar='S',
                   help='realtime run length (default %(default)s s)')
    p.add_argument('--out', default='out/bench')
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=cmd_bench)


def run_and_summarize(config, scenario, controller, mode, out, duration=None, force_bag=None):
    """Run the graph once; return ``(GraphResult, Analysis, LoopTiming)``."""
    from .analysis import analyze
    from .graph import GraphError, run_graph
    from .run_data import read_run
    from .timing import loop_timing

    for path in (config, scenario):
        if not Path(path).is_file():
            raise UserError(f'{path}: no such file')
    if force_bag is not None and not Path(force_bag).exists():
        raise UserError(f'--force-bag {force_bag}: no such bag')
    try:
        result = run_graph(config, scenario, controller, mode, out, duration_s=duration,
                           force_bag=force_bag)
    except GraphError as exc:
        raise UserError(str(exc)) from None
    bad = {n: c for n, c in result.exit_codes.items() if c not in (0, None)}
    if bad:
        ended = ', '.join(f'{n} (exit {c})' for n, c in bad.items())
        raise UserError(f'node(s) ended badly: {ended}')
    return result, analyze(read_run(result.bag_dir)), loop_timing(result.bag_dir)


def cmd_graph(args):
    """Run the graph on a scenario with one or both controllers."""
    from .report import format_analysis, format_comparison
    from .timing import format_timing

    controllers = CONTROLLERS[::-1] if args.controller == 'both' else (args.controller,)
    out = require_empty_dir(args.out)
    analyses = {}
    for controller in controllers:
        run_dir = out / controller if len(controllers) > 1 else out
        result, analysis, timing = run_and_summarize(args.config, args.scenario, controller,
                                                     args.mode, run_dir, args.duration,
                                                     args.force_bag)
        analyses[controller] = analysis
        print(f'== chisel graph --mode {args.mode} --controller {controller}: bag'
              f' {result.bag_dir}')
        print(f'wall {result.wall_time_s:.2f} s (stepping {result.run_time_s:.2f} s,'
              f' {result.num_samples / max(result.run_time_s, 1e-9):.0f} cycles/s),'
              f' {result.num_samples} cycles; CPU s: '
              + ', '.join(f'{n} {c:.2f}' for n, c in result.cpu_s.items() if c is not None))
        print(format_analysis(analysis))
        print(format_timing(timing))
    if len(controllers) == 2:
        print('== comparison (the paper: 2 DOF tracks the virtual model closer)')
        print(format_comparison(analyses['conventional'], analyses['two_dof']))
    return 0


def cmd_bench(args):
    """Realtime figures with the recorder on, then lock-step speed."""
    from .timing import format_timing

    out = require_empty_dir(args.out)
    rt, _, timing = run_and_summarize(args.config, args.scenario, 'two_dof', 'realtime',
                                      out / 'realtime', args.duration)
    t0 = time.perf_counter()
    ls, _, _ = run_and_summarize(args.config, args.scenario, 'two_dof', 'lockstep',
                                 out / 'lockstep')
    lock_wall = time.perf_counter() - t0
    figures = {
        'realtime': dict(timing.to_dict(), duration_s=args.duration,
                         cpu_s={n: c for n, c in rt.cpu_s.items()}),
        'lockstep': {'steps': ls.num_samples, 'stepping_s': ls.run_time_s,
                     'steps_per_s': ls.num_samples / ls.run_time_s if ls.run_time_s else None,
                     'wall_incl_startup_s': lock_wall,
                     'scenario_s': ls.num_samples * 1e-3,
                     'cpu_s': dict(ls.cpu_s)},
    }
    if args.json:
        print(json.dumps(figures, indent=2))
        return 0
    print(f'chisel bench: realtime {args.duration:g} s at the control rate, recorder on')
    print(format_timing(timing))
    cpu = ', '.join(f'{n} {c:.2f}' for n, c in rt.cpu_s.items() if c is not None)
    print(f'  CPU s per process: {cpu}')
    print('  targets (SPEC 9): p99 < 1 ms, < 0.1 % stale cycles, 0 lost samples')
    lk = figures['lockstep']
    print(f'lock-step, default scenario: {lk["steps"]} steps in {lk["stepping_s"]:.2f} s'
          f' ({lk["steps_per_s"]:.0f} steps/s; real time is 1000), {lock_wall:.2f} s'
          ' with start-up')
    return 0
