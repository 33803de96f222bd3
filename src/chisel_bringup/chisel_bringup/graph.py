"""Run the four-node graph and the recorder, supervised (``chisel graph``).

Two deployment shapes (docs/graph.md, "Deployment shapes"):

container (default)
    One ``container`` process composes the four nodes and the recorder under
    one executor (the recorder's writer thread does the disk work).
processes
    Each node and the recorder in its own process, as started by hand with
    ``ros2 run``.

Executables are resolved exactly as ``ros2 run`` does, through the ament index:
``get_package_prefix(pkg) + '/lib/<pkg>/<exe>'``. Each process gets
``--ros-args --params-file CONFIG --params-file OVERRIDES``; the generated
``OVERRIDES`` file holds the run's settings (timing mode, controller, sim time,
``max_steps``, barrier) in node-specific sections, because rcl gives a
node's own section of a parameter file precedence over ``-p`` arguments.

lockstep
    The drive starts the clock once every endpoint (recorder included) is
    matched; the recorder exits by itself once every signal topic holds
    ``max_steps`` messages; then the nodes are stopped.
realtime
    The sensor starts sampling once the graph is discovered; the recorder
    exits after the scenario's last sample (plus a short linger); then the
    nodes are stopped.

Two hosts (``netns``, docs/graph.md, "Two hosts"): the graph split over the
two network namespaces of a :class:`~chisel_bringup.netns.NetnsPair`, the
operator's side (``a``: sensor and recorder) and the device's (``b``: model,
controller, drive), each one container (or its nodes' processes), DDS over
UDP on the veth between them (:func:`two_host_env`).

Stopping is SIGINT, a wait, then SIGKILL, on every way out: the run's end, an
error, Ctrl-C, SIGTERM (:mod:`chisel_bringup.supervise`; a second signal
waits until everything is stopped). A process that dies before the end is an
error naming it.
"""

from dataclasses import dataclass, field
import os
from pathlib import Path
import re
import subprocess
import time

import yaml

from ament_index_python.packages import get_package_prefix

from chisel_analysis.config import load_config
from chisel_analysis.run_data import bag_custom_data
from chisel_bag.info import bag_info
from chisel_bag.reader import read_messages
from chisel_common.graph_endpoints import format_endpoints, graph_endpoints
from chisel_common.topics import GRAPH_TOPICS, WRENCH
from chisel_drive_sim.parameters import reads_force
from chisel_force_sensor.operator import load_operator
from chisel_force_sensor.recorded import read_bag_wrenches

from .live import BRIDGE_NODE, with_bridge
from .supervise import cpu_time_s, polled, signals_deferred, sigterm_raises, stop_processes

__all__ = ['GraphError', 'GraphResult', 'NODES', 'SHAPES', 'SIDES',
           'executable', 'two_host_env', 'run_graph', 'summarize']

#: (package, executable, node name) in start order; the recorder first, so it
#: is matched by the time the data flows.
NODES = (
    ('chisel_bag', 'recorder', 'recorder'),
    ('chisel_virtual_model', 'virtual_model', 'virtual_model'),
    ('chisel_admittance', 'admittance', 'admittance'),
    ('chisel_force_sensor', 'force_sensor', 'force_sensor'),
    ('chisel_drive_sim', 'drive_sim', 'drive_sim'),
)


#: Deployment shapes of :func:`run_graph`.
SHAPES = ('container', 'processes')

#: Lock-step runs publish /clock at every this many steps (see run_graph).
LOCKSTEP_CLOCK_EVERY = 100

#: Niceness increment of the recorder process.
RECORDER_NICE = 5

#: Two hosts: the side (namespace of a NetnsPair) of each node, and the name of
#: that side's container process. The operator holds the force sensor and the
#: recorder (the lab PC); the device the model, controller and drive.
SIDES = {'recorder': 'a', 'force_sensor': 'a', 'virtual_model': 'b', 'admittance': 'b',
         'drive_sim': 'b'}
SIDE_NAMES = {'a': 'operator', 'b': 'device'}


def two_host_env(env, peer_address):
    """``env`` (default: this process's) set up for DDS with one peer host over UDP.

    ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` with ``ROS_STATIC_PEERS`` (the
    peer is also sent discovery by unicast, so no multicast route is needed),
    and ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``: both sides share one kernel and
    one ``/dev/shm``, and Fast DDS may otherwise carry the data over its
    shared-memory transport, never over the link (it does for two processes
    in one namespace; docs/graph.md, "Two hosts", has the measurements).
    (``LOCALHOST`` would accept the static peer but configures its own
    transports, shared memory included, and ignores
    ``FASTDDS_BUILTIN_TRANSPORTS``.)
    """
    out = dict(os.environ if env is None else env)
    out.pop('ROS_LOCALHOST_ONLY', None)
    out.update(ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET', ROS_STATIC_PEERS=peer_address,
               FASTDDS_BUILTIN_TRANSPORTS='UDPv4')
    return out


class GraphError(RuntimeError):
    """A graph run failed; the message names the process and points at its log."""


@dataclass
class GraphResult:
    """What a graph run produced.

    Attributes
    ----------
    bag_dir : pathlib.Path
    out_dir : pathlib.Path
    mode, controller : str
    exit_codes : dict
        Node name -> exit code (negative: killed by that signal).
    logs : dict
        Node name -> log file (stdout and stderr).
    wall_time_s : float
        From the first process start to the recorder's end.
    run_time_s : float
        From the first recorded message to the last (the stepping itself).
    num_samples : int
    cpu_s : dict
        Process name -> CPU time used [s], from ``/proc/<pid>/stat`` before the
        stop, or from the process's exit log line (if it exited by itself).
    steady_cpu_s : dict
        Process name -> CPU time [s] from the start of the stepping (the
        sensor's or the drive's start line in its log) to the end: the loop's
        cost without start-up (imports, discovery).
    steady_wall_s : float
        Wall time of that same span [s].
    link : dict
        Two hosts: side -> :class:`~chisel_bringup.netns.LinkCounters` of its
        veth end over the run (from before the first start to after the stop).
    """

    bag_dir: Path
    out_dir: Path
    mode: str
    controller: str
    exit_codes: dict = field(default_factory=dict)
    logs: dict = field(default_factory=dict)
    wall_time_s: float = 0.0
    run_time_s: float = 0.0
    num_samples: int = 0
    pids: dict = field(default_factory=dict)
    cpu_s: dict = field(default_factory=dict)
    steady_cpu_s: dict = field(default_factory=dict)
    steady_wall_s: float = 0.0
    link: dict = field(default_factory=dict)


def executable(package, name):
    """Path of ``name`` in ``package``, resolved like ``ros2 run`` (the ament index)."""
    return os.path.join(get_package_prefix(package), 'lib', package, name)


def _write_overrides(path, params):
    doc = {f'/chisel/{node}': {'ros__parameters': values} for node, values in params.items()}
    Path(path).write_text(yaml.safe_dump(doc, sort_keys=False))


def run_graph(config_path, scenario_path, controller='two_dof', mode='lockstep',
              out_dir='graph_run', *, duration_s=None, extra_params=None, timeout_s=120.0,
              env=None, on_started=None, margin_s=2.0, force_bag=None, shape='container',
              recorder='composed', netns=None, axes=None, device=None, live_port=None):
    """Start the graph, run the scenario to its end, stop everything, return the result.

    Parameters
    ----------
    config_path : path-like
        The ROS 2 parameter file (``config/chisel.yaml``).
    scenario_path : path-like
        Operator scenario for the sensor.
    controller : {'two_dof', 'conventional'}
    mode : {'lockstep', 'realtime'}
    out_dir : path-like
        Created; receives ``bag/``, ``logs/`` and ``overrides.yaml``.
    duration_s : float, optional
        Run this long (default: the scenario's duration; longer runs go on
        with the operator's hand off the chisel).
    extra_params : dict, optional
        ``{node: {name: value}}`` added to the generated overrides.
    timeout_s : float
        Give up (and stop everything) after this long.
    env : dict, optional
        Environment of the processes (default: this process's). Set
        ``ROS_DOMAIN_ID`` there to isolate the run.
    on_started : callable, optional
        ``on_started(procs)`` with ``{node: Popen}`` once all are started
        (fault tests kill one of them from there).
    margin_s : float
        Realtime mode: extra time allowed for start-up and discovery.
    force_bag : path-like, optional
        Operator replay: the sensor publishes the wrench recorded in this bag
        (``source: bag``) instead of the scenario; the run has its length.
    shape : {'container', 'processes'}
        One container process for the graph, or one process per node.
    recorder : {'composed', 'process'}
        Container shape: the recorder in the container, or in its own process.
    netns : chisel_bringup.netns.NetnsPair, optional
        Two hosts: a created pair; each node runs on its side (:data:`SIDES`),
        one container per side in the container shape, with
        :func:`two_host_env` pointing at the other side. ``env`` is the base.
    axes : {3, 5}, optional
        The ``axes`` of every node (default: the config file's).
    device : path-like, optional
        A device file (``config/devices/*.yaml``): a second parameter file of the
        drive and the sensor, after the config and before the run's overrides
        (docs/design.md, *Device files*).
    live_port : int, optional
        The live view: a ``foxglove_bridge`` on this port beside the recorder
        (:func:`~chisel_bringup.live.with_bridge`; docs/design.md, "Live view").

    Returns
    -------
    GraphResult

    Raises
    ------
    GraphError
        If a node exits before the end, or the run times out.
    """
    if shape not in SHAPES:
        raise ValueError(f'shape must be one of {SHAPES}, got {shape!r}')
    if recorder not in ('composed', 'process'):
        raise ValueError(f"recorder must be 'composed' or 'process', got {recorder!r}")
    if netns is not None and recorder != 'composed':
        raise ValueError("two hosts (netns) compose the recorder on the operator's side")
    config_path = Path(config_path).resolve()
    scenario_path = Path(scenario_path).resolve()
    out_dir = Path(out_dir).resolve()
    (out_dir / 'logs').mkdir(parents=True, exist_ok=True)
    bag_dir = out_dir / 'bag'
    if device is not None:
        device = Path(device).resolve()
    config = load_config(config_path, axes=axes, device=device)
    # The run's period: the config's, unless the run overrides it (chisel bench --period).
    dt_s = (extra_params or {}).get('drive_sim', {}).get(
        'control_period_s', config['drive_sim']['control_period_s'])
    scenario = load_operator(scenario_path, dt_s)  # scripted, or a hand in the loop
    n = scenario.num_samples()
    if force_bag is not None:
        force_bag = Path(force_bag).resolve()
        n = len(read_bag_wrenches(force_bag, WRENCH))
    if duration_s is not None:
        # Past the scenario's end the operator has let go (zero force plus
        # sensor noise), so a benchmark can run longer than the scenario.
        n = max(1, int(round(duration_s / dt_s)))
    lockstep = mode == 'lockstep'
    common = {'timing_mode': mode}
    if lockstep:
        common['use_sim_time'] = True
    params = {
        'force_sensor': dict(common, scenario_file=str(scenario_path),
                             **({'source': 'bag', 'bag_path': str(force_bag)}
                                if force_bag is not None else {})),
        'virtual_model': dict(common),
        # The managed nodes: their processes configure and activate them
        # (docs/design.md, "Managed nodes"), whatever the config file says.
        'admittance': dict(common, controller=controller, autostart=True),
        'drive_sim': dict(common, autostart=True),
        'recorder': dict(common, output_dir=str(bag_dir), stop_after_cycles=n,
                         custom_data=';'.join(f'{k}={v}' for k, v in bag_custom_data(
                             config, controller, f'chisel graph --mode {mode}').items())
                         + f';chisel.scenario={scenario.name}'
                         + (f';chisel.device={device.stem}' if device is not None else '')),
    }
    ends = format_endpoints(graph_endpoints(recorder=True, lockstep=lockstep,
                                            drive_reads_wrench=reads_force(config['drive_sim'])))
    # Between processes, matching the other processes' readers and writers can
    # trail their discovery by more than 0.5 s on a loaded machine; a sample sent
    # to a reader not yet matched is lost (lock-step: the ring stalls; realtime:
    # a short run's bag can lack a topic). In one container they match at once.
    one_process = shape == 'container' and netns is None
    if lockstep:
        # /clock wakes five sim-time nodes and the sensor, about 0.6 ms a
        # message in the container; publishing it every 100th step (the sensor
        # looking 200 samples ahead) makes the ring ~1.5x as fast as every 10th,
        # and no computation reads the clock (every value is keyed by its stamp;
        # the recorder logs a graph message at its stamp). docs/graph.md, "Timing modes".
        params['drive_sim'].update(max_steps=n, start_barrier=ends,
                                   clock_every_steps=LOCKSTEP_CLOCK_EVERY,
                                   settle_s=0.5 if one_process else 2.0)
        params['force_sensor'].update(lookahead_samples=2 * LOCKSTEP_CLOCK_EVERY,
                                      start_barrier=ends)
    else:
        params['force_sensor'].update(start_barrier=ends,
                                      start_delay_s=0.5 if one_process else 2.0)
    if live_port is not None:
        params['foxglove_bridge'] = dict(common, port=int(live_port))
    if axes is not None:
        for values in params.values():
            values['axes'] = axes
    for node, values in (extra_params or {}).items():
        params.setdefault(node, {}).update(values)
    overrides = out_dir / 'overrides.yaml'
    _write_overrides(overrides, params)

    result = GraphResult(bag_dir=bag_dir, out_dir=out_dir, mode=mode, controller=controller,
                         num_samples=n)
    launches = _launches(shape, recorder, two_hosts=netns is not None)
    launches = with_bridge(launches, shape) if live_port is not None else launches
    # The process holding the recorder ends the run (the recorder is done).
    finisher = next(name for name, nodes in launches if 'recorder' in nodes)
    link_at_start = _link_counters(netns)
    procs = {}
    logs = []
    cpu_at_start = None
    t0 = time.monotonic()
    with sigterm_raises():
        try:
            for name, nodes in launches:
                if name in ('container',) + tuple(SIDE_NAMES.values()):
                    args = [executable('chisel_bringup', 'container'), '--nodes', ','.join(nodes)]
                    if netns is not None:
                        # A start barrier on one host cannot see the other host's
                        # intra-process subscribers: every link over DDS.
                        args += ['--intra-process', 'off']
                else:
                    package, exe, _ = next(e for e in NODES + (BRIDGE_NODE,) if e[2] == name)
                    args = [executable(package, exe)]
                args.append('--ros-args')
                if name != 'recorder':
                    args += ['--params-file', str(config_path)]
                    if device is not None:
                        args += ['--params-file', str(device)]
                args += ['--params-file', str(overrides)]
                log_path = out_dir / 'logs' / f'{name}.log'
                log = open(log_path, 'w')
                logs.append(log)
                for node in nodes:
                    result.logs[node] = log_path
                result.logs[name] = log_path
                # A recorder process is off the control path and buffers (keep-all
                # in lock-step, deep keep-last in realtime): it yields the CPU.
                nice = (lambda: os.nice(RECORDER_NICE)) if name == 'recorder' else None
                proc_env = env
                if netns is not None:
                    side = SIDES.get(nodes[0], 'a')  # the bridge: beside the recorder
                    args = netns.command(side, args)
                    proc_env = two_host_env(env, netns.addresses[netns.peer(side)])
                with signals_deferred():  # a started process is always in procs
                    procs[name] = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT,
                                                   env=proc_env, start_new_session=True,
                                                   preexec_fn=nice)
                result.pids[name] = procs[name].pid
            if on_started is not None:
                on_started(procs)
            deadline = t0 + timeout_s
            if not lockstep:
                deadline = min(deadline, t0 + n * dt_s + margin_s + 10.0)
            last = procs[finisher]
            start_log = result.logs['force_sensor' if not lockstep else 'drive_sim']
            start_marker = 'sampling started' if not lockstep else 'starting the clock'
            cpu_at_start = steady_t0 = None
            # Every poll through polled(): a signal acts between polls, never
            # inside one (it would leave the process unreapable).
            while polled(last) is None:
                if cpu_at_start is None and _log_has(start_log, start_marker):
                    cpu_at_start = {name: cpu_time_s(p.pid) for name, p in procs.items()}
                    steady_t0 = time.monotonic()
                for name, proc in procs.items():
                    code = polled(proc)
                    if name != finisher and code is not None and on_started is None:
                        raise GraphError(f'{name} exited early with code {code}; see '
                                         f'{result.logs[name]}: {_tail(result.logs[name])}')
                if time.monotonic() > deadline:
                    raise GraphError(f'graph run timed out after {deadline - t0:.0f} s; logs'
                                     f' in {out_dir / "logs"}')
                time.sleep(0.05)
            result.wall_time_s = time.monotonic() - t0
            if last.returncode != 0:
                raise GraphError(f'{finisher} exited early with code {last.returncode}; see '
                                 f'{result.logs[finisher]}: {_tail(result.logs[finisher])}')
        finally:
            with signals_deferred():
                result.cpu_s = {name: cpu_time_s(p.pid) for name, p in procs.items()}
                t_end = time.monotonic()
                stop_processes([p for name, p in procs.items() if name != finisher])
                stop_processes([p for name, p in procs.items() if name == finisher])
                for log in logs:
                    log.close()
            if link_at_start:
                result.link = {side: counters - link_at_start[side]
                               for side, counters in _link_counters(netns).items()}
            result.exit_codes = {name: p.returncode for name, p in procs.items()}
            for name, cpu in result.cpu_s.items():
                if cpu is None:
                    result.cpu_s[name] = _logged_cpu_s(result.logs[name])
            if cpu_at_start is not None:
                result.steady_wall_s = t_end - steady_t0
                result.steady_cpu_s = {
                    name: cpu - cpu_at_start[name] for name, cpu in result.cpu_s.items()
                    if cpu is not None and cpu_at_start.get(name) is not None}
    if lockstep:
        result.run_time_s = _lockstep_wall_time(result.logs['drive_sim'],
                                                result.logs['recorder'])
    else:
        try:
            times = [m.log_time_ns for m in read_messages(bag_dir, topics=[GRAPH_TOPICS[0]])]
            if times:
                result.run_time_s = (times[-1] - times[0]) * 1e-9
        except Exception:  # noqa: BLE001 - the caller checks the bag; this is informative
            pass
    return result


def _link_counters(netns):
    return {} if netns is None else {side: netns.counters(side) for side in netns.SIDES}


def _launches(shape, recorder, two_hosts=False):
    """``[(process name, node names)]`` in start order."""
    order = [node for _, _, node in NODES]
    if shape == 'processes':
        return [(node, (node,)) for node in order]
    if two_hosts:
        return [(SIDE_NAMES[side], tuple(n for n in order if SIDES[n] == side))
                for side in sorted(SIDE_NAMES)]
    composed = tuple(n for n in order if n != 'recorder' or recorder == 'composed')
    launches = [('container', composed)]
    if recorder == 'process':
        launches.insert(0, ('recorder', ('recorder',)))
    return launches


_LOG_TIME = re.compile(r'\[(\d+\.\d+)\]')


def _lockstep_wall_time(drive_log, recorder_log):
    # The bag's receive times are sim time in lock-step; the drive logs (in
    # wall time, as rcutils does) when it starts the clock, the recorder when
    # it holds every cycle (the two may share one container log).
    start = end = None
    try:
        for path in dict.fromkeys((drive_log, recorder_log)):
            for line in Path(path).read_text().splitlines():
                m = _LOG_TIME.search(line)
                if not m:
                    continue
                if 'starting the clock' in line:
                    start = float(m.group(1))
                elif 'cycles recorded' in line:
                    end = float(m.group(1))
    except OSError:
        return 0.0
    return end - start if start is not None and end is not None else 0.0


_CPU_LINE = re.compile(r'cpu time (\d+\.\d+) s')


def _logged_cpu_s(log_path):
    try:
        found = _CPU_LINE.findall(Path(log_path).read_text())
    except OSError:
        return None
    return float(found[-1]) if found else None


def _log_has(path, marker):
    try:
        return marker in Path(path).read_text()
    except OSError:
        return False


def _tail(path, lines=3):
    try:
        text = Path(path).read_text().strip().splitlines()
    except OSError:
        return ''
    return ' | '.join(text[-lines:])


def summarize(bag_dir):
    """Per-topic message counts and achieved rates of a graph bag.

    Returns
    -------
    dict
        ``{topic: {'count': n, 'rate_hz': r}}`` from the receive times (the
        bag's message index, via :func:`~chisel_bag.info.bag_info`).
    """
    return {t.name: {'count': t.message_count, 'rate_hz': t.rate_hz or 0.0}
            for t in bag_info(bag_dir).topics}
