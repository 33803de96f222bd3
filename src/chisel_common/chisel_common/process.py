"""A node process: :func:`main` / :func:`run_nodes`, its executor and its scheduling.

:func:`run_nodes` is the ``demo_nodes_py`` main() pattern for one node or the
whole graph in one process, with a clean SIGINT/SIGTERM shutdown. It builds
the process's :class:`~chisel_common.context.ProcessContext` (its
:class:`~chisel_common.loop.ControlLoop`: timers on the executor's thread, idle
work between cycles; and, for the container, the intra-process delivery) and
hands it to every node factory. In realtime mode the executor's thread runs
under SCHED_FIFO with memory locked, where permitted.

Executor (docs/graph.md "Executor and shutdown"): the
``rclpy.experimental.EventsExecutor`` runs the lock-step ring about twice as
fast as the ``SingleThreadedExecutor``, but its ``spin()`` holds the GIL inside
C++ and neither rclpy's signal handlers nor Python's ever get to run: the
process would hang on SIGINT and on SIGTERM. Its ``spin_once(timeout)``
returns to Python, so :class:`~chisel_common.loop.ControlLoop` spins it with
Python signal handlers that end the loop; shutdown takes at most 0.1 s. Set
``CHISEL_EXECUTOR=single`` to use the ``SingleThreadedExecutor`` instead.
"""

import ctypes
import faulthandler
import gc
import os
import signal
import sys
import threading
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from chisel_common.context import ManagedGraphNode, ProcessContext
from chisel_common.intra_process import IntraProcess
from chisel_common.loop import ControlLoop
from chisel_common.node_params import StartupError
from chisel_common.params import ParameterError

__all__ = ['make_executor', 'realtime_scheduling', 'middleware_threads_realtime',
           'DEFAULT_RT_PRIORITY', 'OFF_PATH_PRIORITY_BELOW', 'REALTIME_SWITCH_INTERVAL_S',
           'MIDDLEWARE_THREAD_PREFIX',
           'main', 'run_nodes']


def make_executor():
    """Return the executor of every node process (module docstring: why this one)."""
    if os.environ.get('CHISEL_EXECUTOR', 'events') == 'single':
        return SingleThreadedExecutor()
    from rclpy.experimental import EventsExecutor
    return EventsExecutor()


#: SCHED_FIFO priority of a realtime control process (``CHISEL_RT_PRIORITY``
#: overrides it; 0 keeps normal scheduling). Below the kernel's own threads
#: (50 for interrupt threads on PREEMPT_RT), as ros2_control's controller
#: manager does.
DEFAULT_RT_PRIORITY = 40

#: SCHED_FIFO priorities a realtime process off the control path runs below
#: the control processes (the recorder in a process of its own, with its
#: deep history): still above every normal process on the machine, so a
#: loaded machine does not starve it, but behind the control loops and
#: their DDS threads.
OFF_PATH_PRIORITY_BELOW = 10

#: CPython's GIL switch interval in a realtime process [s] (run_nodes).
REALTIME_SWITCH_INTERVAL_S = 1e-4

#: After the managed nodes' last transitions at the end of a process: time for
#: their transition events (``~/transition_event``, reliable) and last status
#: to reach the subscribers before the writers are destroyed, which drops
#: unacknowledged samples (docs/design.md, "Managed nodes").
MANAGED_LINGER_S = 0.1
#: If the teardown after the spin (our nodes' close, then rclpy's executor
#: shutdown, destroy_node and shutdown) takes longer than this, every thread's
#: Python stack is written to stderr (faulthandler; the process goes on). It is
#: below the supervisor's 5 s before SIGKILL, so a process that hangs in its
#: teardown leaves in its log where it hung (docs/design.md, *Faults and restarts*).
TEARDOWN_DUMP_S = 4.0

#: rclpy's ``destroy_node`` and ``shutdown`` at the end of a process get this
#: long [s]; past it the process writes every thread's stack and one line and
#: exits with its code without them, before the supervisor's SIGKILL at 5 s.
#: ``destroy_node`` can wait for ever for its handle to be "not in use" after
#: the EventsExecutor's shutdown (seen once in a fresh clone on 2026-12-24:
#: a floor process that had logged its figures; docs/design.md, *Faults and
#: restarts*).
DESTROY_LIMIT_S = 3.0

_MCL_CURRENT, _MCL_FUTURE, _MCL_ONFAULT = 1, 2, 4

#: Fast DDS names the threads it starts ``dds.<kind>...``: the shared-memory and
#: UDP receivers (``dds.shm.<port>``, ``dds.udp.<port>``), the timed events
#: (``dds.ev.<n>``), asynchronous writers (``dds.asyn...``).
MIDDLEWARE_THREAD_PREFIX = 'dds.'


def realtime_scheduling(priority=None, below=0):
    """Run the calling thread under SCHED_FIFO with memory locked, where permitted.

    The process's DDS threads run one priority lower
    (:func:`middleware_threads_realtime`).

    Parameters
    ----------
    priority : int, optional
        SCHED_FIFO priority (1-99); ``None`` reads ``CHISEL_RT_PRIORITY``
        (default :data:`DEFAULT_RT_PRIORITY`); 0 leaves scheduling alone.
    below : int
        Run this much below ``priority`` (a process off the control path,
        :data:`OFF_PATH_PRIORITY_BELOW`); at 0 or less, scheduling stays alone.

    Returns
    -------
    str
        One line saying what was set, or why normal scheduling stays.
    """
    if priority is None:
        try:
            priority = int(os.environ.get('CHISEL_RT_PRIORITY', DEFAULT_RT_PRIORITY))
        except ValueError:
            return ('CHISEL_RT_PRIORITY must be an integer 0-99:'
                    ' normal scheduling')
    if priority > 0:
        priority -= below
    if priority <= 0:
        return 'realtime scheduling off (priority 0 or below): normal scheduling'
    parts = []
    # Memory first, at the priority the process started with: faulting in and
    # locking every mapping takes a while (about 0.25 s for a process with
    # numba's LLVM loaded, docs/results.md, "Compiled cores in the nodes"),
    # and under SCHED_FIFO that time is taken from the running processes'
    # control loops of the same priority.
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        # Everything mapped now is faulted in and locked (code, heap); later
        # allocations are locked as they are touched (MCL_ONFAULT): populating
        # each new mapping at once (plain MCL_FUTURE) stalls the cycle that
        # allocates a large buffer, such as the recorder's chunk
        # (docs/results.md, "The realtime settings in chisel_common").
        for flags in (_MCL_CURRENT, _MCL_CURRENT | _MCL_FUTURE | _MCL_ONFAULT):
            if libc.mlockall(flags) != 0:
                raise OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()))
        locked = 'memory locked'
    except (OSError, AttributeError) as exc:
        locked = f'memory not locked ({exc})'
    try:
        # pid 0 is the calling thread: the executor's. Threads started later
        # (a recorder's writer) inherit it unless they lower themselves.
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(min(priority, 99)))
        parts.append(f'SCHED_FIFO {min(priority, 99)}')
        parts.append(middleware_threads_realtime(min(priority, 99) - 1))
    except (PermissionError, OSError, AttributeError) as exc:
        parts.append(f'SCHED_FIFO not permitted ({exc.__class__.__name__}): normal scheduling')
    parts += [locked, _hold_cpu_wakeup_latency()]
    return ', '.join(parts)


def middleware_threads_realtime(priority):
    """Run this process's DDS threads under SCHED_FIFO ``priority``; return one line.

    A message from another process reaches the executor's thread through the
    receiving process's DDS thread (Fast DDS's shared-memory or UDP receiver,
    which takes the sample and wakes the executor). At normal scheduling that
    thread waits behind every SCHED_FIFO thread on the machine, the executor's
    of this process and those of the others, while the executor waits for
    its data: one process per node on two cores then misses cycles for want
    of a thread that needs microseconds (docs/results.md, "What each lever
    bought"). One below the executor's priority: it runs as soon as a CPU has
    no control loop to run, before any normal thread. ``CHISEL_DDS_PRIORITY``
    overrides ``priority`` (0: leave the DDS threads alone).
    """
    setting = os.environ.get('CHISEL_DDS_PRIORITY')
    if setting is not None:
        try:
            priority = int(setting)
        except ValueError:
            return 'CHISEL_DDS_PRIORITY must be an integer 0-99: DDS threads left alone'
    if priority <= 0:
        return 'DDS threads left alone'
    priority = min(priority, 99)
    done = 0
    for tid in os.listdir('/proc/self/task'):
        try:
            with open(f'/proc/self/task/{tid}/comm') as comm:
                if not comm.read().startswith(MIDDLEWARE_THREAD_PREFIX):
                    continue
            os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(priority))
            done += 1
        except OSError:
            continue  # a thread that ended meanwhile, or not permitted
    return f'{done} DDS threads SCHED_FIFO {priority}'


_CPU_LATENCY_FD = []


def _hold_cpu_wakeup_latency():
    """Ask the kernel for idle CPUs that wake at once, as long as this process runs.

    Writing a latency to ``/dev/cpu_dma_latency`` (and keeping it open) is the
    kernel's PM QoS request that cyclictest and tuned's latency-performance
    profile make: idle CPUs then poll instead of halting, so a virtual CPU
    does not wake late from a halt (docs/results.md, "The realtime settings
    in chisel_common"). The cost: idle CPUs spin (the host sees them busy); the
    process's own CPU time is unchanged. ``CHISEL_CPU_LATENCY_US`` sets the
    request (``off``: none).
    """
    setting = os.environ.get('CHISEL_CPU_LATENCY_US', '0')
    if setting == 'off':
        return 'CPU wake-up latency not requested'
    try:
        latency_us = int(setting)
        fd = os.open('/dev/cpu_dma_latency', os.O_WRONLY)
        os.write(fd, latency_us.to_bytes(4, sys.byteorder, signed=True))
    except (OSError, ValueError) as exc:
        return f'CPU wake-up latency not requested ({exc})'
    _CPU_LATENCY_FD.append(fd)  # the request lasts while the file is open
    return f'CPU wake-up latency {latency_us} us requested'


def main(node_factory, args=None, name='node', priority_below=0):
    """Run one node until SIGINT/SIGTERM: the ``demo_nodes_py`` pattern.

    Parameters
    ----------
    node_factory : callable
        ``node_factory(process_context=ProcessContext)`` builds the node
        (after ``rclpy.init``), a node class taking ``process_context`` too. A
        :class:`~chisel_common.node_params.StartupError` (or
        ``ParameterError``) it raises is printed as one line on stderr and the
        process exits with code 2.
    args : list of str, optional
        Command-line arguments (``--ros-args ...``); ``None`` means ``sys.argv``.
    name : str
        Prefix of the one-line start-up error when the node has none.
    priority_below : int
        As for :func:`run_nodes` (the recorder's process:
        :data:`OFF_PATH_PRIORITY_BELOW`).

    Returns
    -------
    int
        Exit code: 0 after a clean shutdown, 2 after a start-up error.
    """
    return run_nodes([node_factory], args=args, name=name, priority_below=priority_below)


def _destroy_within(nodes, name, code, fatal):
    """Destroy ``nodes`` and shut rclpy down, or exit with ``code`` after DESTROY_LIMIT_S.

    The process's work is done (its figures logged, its bag finalized): a hang
    in rclpy's own teardown must not turn that into a SIGKILL. The destroying
    runs on a thread of its own; if it is not done in time, every thread's
    stack and one line go to stderr (then the nodes' ``fatal`` lines, which
    are always the last) and the process ends with ``os._exit(code)``.
    """
    done = threading.Event()

    def destroy():
        try:
            for node in nodes:
                node.destroy_node()
            rclpy.try_shutdown()
        finally:
            done.set()
    threading.Thread(target=destroy, name='destroy_nodes', daemon=True).start()
    if not done.wait(DESTROY_LIMIT_S):
        faulthandler.dump_traceback(all_threads=True)
        print(f'{name}: rclpy did not finish destroying the nodes within'
              f' {DESTROY_LIMIT_S:g} s (stacks above); exiting without it',
              file=sys.stderr, flush=True)
        if fatal:
            print('\n'.join(fatal), file=sys.stderr, flush=True)
        sys.stdout.flush()
        os._exit(code)


def run_nodes(node_factories, args=None, name='node', realtime=True, before_spin=None,
              intra_process=None, priority_below=0):
    """Run several nodes in one process under one executor until SIGINT/SIGTERM.

    A node process (:func:`main`) runs one; the container
    (``chisel_bringup.container``) runs the whole graph, as a ROS 2 component
    container does. The run ends on a signal, or when any node sets
    ``done = True``; a node that also sets ``fatal`` to a one-line reason
    makes the process print it and exit with code 2.

    Parameters
    ----------
    node_factories : sequence of callable
        Each builds one node after ``rclpy.init``, in order, called as
        ``factory(process_context=context)`` with the process's
        :class:`~chisel_common.context.ProcessContext` (its control loop and,
        with ``intra_process``, its intra-process delivery).
    args : list of str, optional
        ``--ros-args ...``; ``None`` means ``sys.argv``.
    name : str
        Prefix of a start-up error that names no node.
    realtime : bool
        If any node runs in realtime mode (``node.mode == 'realtime'``), put
        the executor's thread under SCHED_FIFO with memory locked
        (:func:`realtime_scheduling`). Lock-step runs are batch jobs and keep
        normal scheduling.
    before_spin : callable, optional
        ``before_spin(nodes)`` once every node is built.
    intra_process : iterable of str, optional
        Names of the nodes built here: links between them go past DDS
        (:class:`~chisel_common.intra_process.IntraProcess`).
        ``None``: DDS for every link.
    priority_below : int
        Realtime: run this many SCHED_FIFO priorities below the control
        loops' (:func:`realtime_scheduling`'s ``below``).

    Returns
    -------
    int
        0 after a clean shutdown, 2 after a start-up error.
    """
    try:
        loop = ControlLoop()
    except StartupError as exc:
        print(str(exc), file=sys.stderr, flush=True)
        return 2
    # rclpy's own handlers only shut the context down, which an EventsExecutor
    # never notices; Python handlers end the spin loop below instead.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    intra = IntraProcess(intra_process) if intra_process is not None else None
    context = ProcessContext(loop, intra)
    stop = []

    def request_stop(signum, frame):
        stop.append(signum)

    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    nodes = []
    executor = None
    code = 0
    try:
        for factory in node_factories:
            nodes.append(factory(process_context=context))
        for node in nodes:
            if isinstance(node, ManagedGraphNode) and node.autostart:
                node.start_managed()
        if before_spin is not None:
            before_spin(nodes)
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        # Everything built so far lives as long as the process: keep it out of
        # the cyclic collector, so a full collection never stalls a 1 kHz
        # cycle; the young generation is collected rarely (the 1 kHz path
        # allocates no reference cycles).
        gc.collect()
        gc.freeze()
        gc.set_threshold(50_000, 50, 100)
        # The realtime priority last: the start-up work above (and the memory
        # locking) runs at normal priority, so a process starting beside a
        # running graph (a restarted node) takes no time from its control loops.
        if realtime and any(getattr(n, 'mode', None) == 'realtime' for n in nodes):
            nodes[0].get_logger().info(realtime_scheduling(below=priority_below))
            # Another Python thread (the recorder's sync thread) holding the
            # GIL hands it over within this interval (CPython's default: 5 ms).
            sys.setswitchinterval(REALTIME_SWITCH_INTERVAL_S)
        # spin_once returns to Python at least every 0.1 s, where the signal
        # handlers run.
        loop.spin(executor, lambda: not stop and rclpy.ok()
                  and not any(getattr(n, 'done', False) for n in nodes), intra_process=intra)
    except StartupError as exc:
        print(str(exc), file=sys.stderr, flush=True)
        code = 2
    except ParameterError as exc:
        print(f'{name}: {exc}', file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        faulthandler.dump_traceback_later(TEARDOWN_DUMP_S, exit=False)
        if nodes:
            nodes[0].get_logger().info(f'cpu time {time.process_time():.3f} s')
            if loop.cpu_account is not None:
                nodes[0].get_logger().info(loop.cpu_account.log_line())
        try:
            managed = [n for n in nodes if isinstance(n, ManagedGraphNode)]
            for node in managed:
                node.stop_managed()
            if managed:
                time.sleep(MANAGED_LINGER_S)
            for node in nodes:
                close = getattr(node, 'close', None)
                if close is not None:
                    close()
        finally:
            if executor is not None:
                executor.shutdown(timeout_sec=1.0)
            fatal = [n.fatal for n in nodes if getattr(n, 'fatal', None)]
            if fatal:
                code = 2
            _destroy_within(nodes, name, code, fatal)
        faulthandler.cancel_dump_traceback_later()
        if fatal:
            # A node found at run time that it cannot go on: its one-line
            # reason is the last thing the process prints.
            print('\n'.join(fatal), file=sys.stderr, flush=True)
        for s, handler in previous.items():
            signal.signal(s, handler)
    return code
