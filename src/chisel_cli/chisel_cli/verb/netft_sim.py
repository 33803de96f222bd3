"""``chisel netft-sim``: a simulated ATI Net F/T speaking RDT over UDP (no sensor needed).

Run it, then the force sensor with ``source: netft`` and ``netft.address`` /
``netft.port`` pointing at it (README.md, "Connecting a real ATI Net F/T").
"""

import errno
import signal

from chisel_force_sensor.netft import RDT_PORT, Calibration
from chisel_force_sensor.netft_sim import NetFTSimulator, constant_wrench, scenario_wrench
from chisel_force_sensor.scenario import ScenarioError, load_scenario

from ..options import UserError, config_file

HELP = 'a simulated ATI Net F/T streaming RDT over UDP'


def add_arguments(parser):
    """Add the flags of ``chisel netft-sim``."""
    parser.add_argument('--address', default='127.0.0.1',
                        help='IPv4 address to serve on (default %(default)s: this host only)')
    parser.add_argument('--port', type=int, default=RDT_PORT,
                        help='UDP port (default %(default)s, the Net F/T\'s)')
    source = parser.add_mutually_exclusive_group()
    source.add_argument('--wrench', type=float, nargs=6, metavar=('FX', 'FY', 'FZ', 'TX', 'TY',
                                                                  'TZ'),
                        help='stream this constant wrench [N, N m] (default: zero)')
    source.add_argument('--scenario', type=config_file, metavar='YAML',
                        help='stream an operator scenario (zero after its end)')
    parser.add_argument('--rate', type=float, default=1000.0, metavar='HZ',
                        help='records per second (default %(default)g; the device: up to 7000)')
    parser.add_argument('--counts-per-force', type=float, default=1e6,
                        help='calibration counts per N (default %(default)g)')
    parser.add_argument('--counts-per-torque', type=float, default=1e6,
                        help='calibration counts per N m (default %(default)g)')
    parser.add_argument('--status', type=lambda s: int(s, 0), default=0,
                        help='status word of every record (default 0: healthy)')
    parser.add_argument('--drop', type=float, default=0.0, metavar='P',
                        help='probability a record is lost (default 0)')
    parser.add_argument('--reorder', type=float, default=0.0, metavar='P',
                        help='probability a record is sent after the next (default 0)')
    parser.add_argument('--silent-after', type=float, default=None, metavar='S',
                        help='fall silent S seconds after the first start request')
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help='exit after S seconds (default: run until Ctrl-C)')
    parser.add_argument('--seed', type=int, default=0, help='of the drops and swaps')


def main(args):
    """Serve RDT until Ctrl-C (or ``--duration``)."""
    try:
        calibration = Calibration(args.counts_per_force, args.counts_per_torque)
        if args.scenario:
            wrench_at = scenario_wrench(load_scenario(args.scenario))
        else:
            wrench_at = constant_wrench(args.wrench or [0.0] * 6)
        sim = NetFTSimulator(args.address, args.port, wrench_at, calibration,
                             rate_hz=args.rate, status=args.status, drop_rate=args.drop,
                             reorder_rate=args.reorder, silent_after_s=args.silent_after,
                             seed=args.seed)
    except ScenarioError as exc:
        raise UserError(str(exc)) from None
    except ValueError as exc:
        raise UserError(str(exc)) from None
    except OSError as exc:
        why = 'port in use' if exc.errno == errno.EADDRINUSE else exc.strerror
        raise UserError(f'{args.address}:{args.port}: {why}') from None
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    with sim:
        print(f'chisel netft-sim: RDT on {sim.address}:{sim.port}, {args.rate:g} Hz',
              flush=True)
        try:
            sim.serve(args.duration, should_stop=lambda: bool(stop))
        except KeyboardInterrupt:
            pass
        print(f'chisel netft-sim: {sim.sent} records sent (last sequence {sim.last_sent},'
              f' {sim.dropped} dropped, {sim.swapped} sent late), {sim.requests} requests'
              f' ({sim.bad_requests} malformed)', flush=True)
    return 0
