"""The ``chisel`` command: simulate, run the graph, inspect and analyse bags.

Every subcommand prints a one-line ``chisel <cmd>: error: ...`` and exits 2 on
bad input (missing file, bad parameter, bad scenario), never a traceback.
``kill -USR1 PID`` makes a running ``chisel`` write every thread's Python stack to
its stderr and go on (where a run that should have ended is waiting).
"""

import argparse
import faulthandler
import signal
import sys

from .options import UserError
# One module per verb (chisel_cli/verb/<verb>.py): add_arguments(parser) and
# main(args). The heavy optional dependencies (matplotlib, python-control, and
# the bag modules with mcap) are imported inside a verb's main, so that
# ``chisel --help`` and the other verbs start fast.
from .verb import (analyze, bag, bench, bode, demo, evaluate, graph, info, netft_sim, play,
                   plot, sim, soak, sweep)

__all__ = ['main', 'build_parser', 'UserError', 'VERBS']

#: The verbs in the order ``chisel --help`` lists them; a verb's name is its module's.
VERBS = (sim, analyze, info, play, bag, soak, demo, plot, bode, sweep, graph, bench, evaluate,
         netft_sim)


def verb_name(module):
    """Return the verb of ``module``: its name, dashes for underscores (netft_sim: netft-sim)."""
    return module.__name__.rpartition('.')[2].replace('_', '-')


def build_parser():
    """Build the argument parser of ``chisel``."""
    parser = argparse.ArgumentParser(prog='chisel', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True)
    for module in VERBS:
        p = sub.add_parser(verb_name(module), help=module.HELP)
        module.add_arguments(p)
        p.set_defaults(func=module.main)
    return parser


def stacks_on_sigusr1():
    """Let SIGUSR1 write every thread's Python stack to the process's stderr; True if set.

    Not where there is no SIGUSR1 or no real stderr (an embedding host, a test
    capturing it): the command then runs as before.
    """
    stderr = sys.__stderr__
    if not hasattr(signal, 'SIGUSR1') or stderr is None:
        return False
    try:
        faulthandler.register(signal.SIGUSR1, file=stderr, all_threads=True)
    except (ValueError, OSError, RuntimeError):
        return False
    return True


def main(argv=None):
    """Entry point of the ``chisel`` executable."""
    stacks_on_sigusr1()
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, 'command', None) == 'analyze' and len(args.bags) > 2:
        parser.error('analyze takes one or two bags')
    try:
        return args.func(args)
    except UserError as exc:
        # One line, whatever the message quotes (YAML and mcap errors span several).
        print(f'chisel {args.command}: error: {" ".join(str(exc).split())}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
