"""Running the benchmark's floor (``chisel bench``): :func:`run_floor`, :class:`FloorResult`.

The floor is the bare chain of a deployment shape (chisel_bringup.floor: the
floor nodes, which import rclpy); this module starts and supervises its
processes as :func:`chisel_bringup.graph.run_graph` does the graph's, and is
ROS-free.
"""

from dataclasses import dataclass, field
from pathlib import Path
import subprocess
import time

from .graph import (SHAPES, SIDE_NAMES, SIDES, GraphError, executable, two_host_env,
                    _link_counters, _log_has, _logged_cpu_s, _tail)
from .supervise import cpu_time_s, polled, signals_deferred, stop_processes

__all__ = ['FloorResult', 'run_floor']


@dataclass
class FloorResult:
    """What a floor run (``container --floor``, one process or one per node) measured.

    Attributes
    ----------
    reports : dict
        Node name -> its ``floor`` report (chisel_bringup.floor).
    cpu_s, steady_cpu_s : float
        CPU time of the floor's processes together [s]: all of it, and from
        the first sample on.
    steady_wall_s : float
        Wall time from the first sample on [s].
    log : pathlib.Path
        The sensor's process's log.
    link : dict
        Two hosts: side -> :class:`~chisel_bringup.netns.LinkCounters` over the run.
    steady_cpu_s_per_process : dict
        Process name -> its CPU time from the first sample on [s]; the names
        are those :func:`run_graph` gives the same shape's processes.
    """

    reports: dict
    cpu_s: float
    steady_cpu_s: float
    steady_wall_s: float
    log: Path
    link: dict = field(default_factory=dict)
    steady_cpu_s_per_process: dict = field(default_factory=dict)


def _floor_launches(shape, two_hosts):
    """``[(process name, floor node names, side or None)]`` of a floor run, in start order."""
    from .floor import FLOOR_NODES  # rclpy: the graph runner itself is ROS-free
    if shape == 'processes':
        return [(node, (node,), SIDES[node] if two_hosts else None) for node in FLOOR_NODES]
    if not two_hosts:
        return [('container', FLOOR_NODES, None)]
    return [(SIDE_NAMES[side], tuple(n for n in FLOOR_NODES if SIDES[n] == side), side)
            for side in sorted(SIDE_NAMES)]


def run_floor(duration_s, out_dir, *, period_s=0.001, env=None, timeout_s=60.0, netns=None,
              shape='container'):
    """Run the benchmark's floor (the bare chain of a deployment shape) for ``duration_s``.

    ``shape='container'``: the four floor nodes in one ``container --floor``.
    ``shape='processes'``: one ``container --floor --nodes NODE
    --intra-process off`` per node, as :func:`run_graph` starts one process
    per node (every link over DDS; a single node's executable has no
    intra-process delivery either). With ``netns`` (two hosts) the chain is
    split as the graph is (:data:`SIDES`): in the container shape the sensor
    in a container on the operator's side, the other three in one on the
    device's, over the same link and DDS settings; the reports and CPU times
    of all processes are taken together.

    Raises
    ------
    GraphError
        If a process fails or times out.
    ValueError
        If ``shape`` is not one of :data:`SHAPES`.
    """
    if shape not in SHAPES:
        raise ValueError(f'shape must be one of {SHAPES}, got {shape!r}')
    # rclpy: imported here, the graph runner itself is ROS-free.
    from .floor import parse_floor_reports
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    launches = _floor_launches(shape, netns is not None)
    procs, logs = {}, {}
    # The sensor's process ends the run (after its samples); the rest are stopped.
    finisher = next(name for name, nodes, _ in launches if 'force_sensor' in nodes)
    link_at_start = _link_counters(netns)
    t0 = time.monotonic()
    cpu_at_start = steady_t0 = None
    try:
        for name, nodes, side in launches:
            logs[name] = out_dir / ('floor.log' if name == 'container' else f'floor_{name}.log')
            args = [executable('chisel_bringup', 'container'), '--floor', f'{duration_s:g}',
                    '--period', f'{period_s:g}', '--nodes', ','.join(nodes)]
            proc_env = env
            if netns is not None or shape == 'processes':
                args += ['--intra-process', 'off']  # as run_graph's sides and processes
            if netns is not None:
                args = netns.command(side, args)
                proc_env = two_host_env(env, netns.addresses[netns.peer(side)])
            with open(logs[name], 'w') as log, signals_deferred():
                procs[name] = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT,
                                               env=proc_env, start_new_session=True)
        sensor = procs[finisher]
        while polled(sensor) is None:  # signals act between polls (supervise.polled)
            if cpu_at_start is None and _log_has(logs[finisher], 'sampling started'):
                cpu_at_start = {name: cpu_time_s(p.pid) for name, p in procs.items()}
                steady_t0 = time.monotonic()
            for name, proc in procs.items():
                if polled(proc) is not None and name != finisher:
                    raise GraphError(f'floor process {name} exited early with code'
                                     f' {proc.returncode}; see {logs[name]}:'
                                     f' {_tail(logs[name])}')
            if time.monotonic() - t0 > timeout_s + duration_s:
                raise GraphError(f'floor run timed out; see {logs[finisher]}')
            time.sleep(0.05)
    finally:
        with signals_deferred():
            t_end = time.monotonic()
            stop_processes([p for name, p in procs.items() if name != finisher])
            stop_processes([p for name, p in procs.items() if name == finisher])
    for name, proc in procs.items():
        if proc.returncode != 0:
            raise GraphError(f'floor process {name} exited with code {proc.returncode}; see'
                             f' {logs[name]}: {_tail(logs[name])}')
    reports, cpu, steady = {}, 0.0, {}
    for name, log_path in logs.items():
        reports.update(parse_floor_reports(log_path.read_text()))
        used = _logged_cpu_s(log_path) or 0.0
        cpu += used
        steady[name] = used - ((cpu_at_start or {}).get(name) or 0.0)
    link = {side: counters - link_at_start[side]
            for side, counters in _link_counters(netns).items()}
    return FloorResult(reports, cpu, sum(steady.values()),
                       t_end - steady_t0 if steady_t0 is not None else 0.0, logs[finisher],
                       link, steady)
