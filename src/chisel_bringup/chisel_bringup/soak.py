"""``chisel soak``: the realtime graph with the recorder for minutes, watched.

One long realtime run of :func:`~chisel_bringup.graph.run_graph` (two-DOF
control on the scenario; past its end the operator has let go), watched from
this process at fixed intervals:

RSS
    ``VmRSS`` of every graph process, from ``/proc/<pid>/status``.
rates, stale cycles, late ticks
    The nodes' own ``/diagnostics`` (a listener node in this process): sensor
    samples and drive steps (= joint states published) per second between the
    statuses' stamps, the controller's stale cycles, the sensor's and the
    drive's late timer ticks.
bag size
    Size of the ``.mcap`` file(s) as the recorder writes them.
CPU
    The graph's processes (``/proc/<pid>/stat``) and the whole machine
    (``/proc/stat``: busy cores, and steal, the time the hypervisor gave this
    virtual machine's CPUs to someone else), so that what other work did to
    the loop's latency shows beside it.

After the run the bag is read back once: per interval the recorded rates of
the wrench and the joint states, and the latency percentiles of sensor sample
to command (the command's header stamp is the sample's ``t_k``; its receive
time at the recorder ends it: in the container the recorder takes it in the
same executor as the drive). The drive's own latency figure on
``/diagnostics`` covers the whole run only (a cumulative histogram), so it is
reported beside the bag's, as a check.

The summary compares the first interval with the last: RSS growth per
process (from the end of the first interval, which holds the start-up
allocations: DDS histories, the writer's first chunks; and from the first
sample), rate and p99. Computing here; :func:`format_interval` and
:func:`format_soak` present. Timing figures are measurements, never test
assertions beyond wide bounds (docs/results.md, "Soak").
"""

from dataclasses import dataclass
import os
from pathlib import Path
import threading
import time

import numpy as np

from chisel_bag.reader import read_messages
from chisel_common import topics
from chisel_common.wire import stamp_ns

from .graph import GraphError, run_graph
from .supervise import cpu_time_s, polled

__all__ = ['SoakError', 'rss_bytes', 'run_soak', 'format_interval', 'format_soak']

#: The graph runs this much longer than the measured intervals [s], so that the
#: last sample is taken while every process still runs (not while it shuts down).
TAIL_S = 3.0

#: The drive's diagnostics key of the run's p99 (sensor sample -> command applied).
_DRIVE_P99 = 'applied_latency_p99_s'


class SoakError(RuntimeError):
    """The soak could not run or a graph process ended early; one line."""


def rss_bytes(pid):
    """Resident set size [bytes] of a process (``VmRSS``), or None if it is gone."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


@dataclass
class _Status:
    stamp_ns: int
    values: dict


class _DiagnosticsListener:
    """The latest ``/diagnostics`` status of every node, from a node in its own context."""

    def __init__(self):
        # rclpy here, not at the top: `chisel --help` imports this module.
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile

        self._context = rclpy.Context()
        rclpy.init(context=self._context)
        self._node = rclpy.create_node('soak_monitor', namespace='/chisel',
                                       context=self._context)
        self.latest = {}
        self._lock = threading.Lock()
        self._node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_array,
                                       QoSProfile(depth=100))
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, name='soak_diagnostics', daemon=True)
        self._thread.start()

    def _on_array(self, msg):
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self._lock:
            for status in msg.status:
                self.latest[status.name.split('/')[-1]] = _Status(
                    stamp, {kv.key: kv.value for kv in status.values})

    def _spin(self):
        while self._running and self._context.ok():
            self._executor.spin_once(timeout_sec=0.1)

    def snapshot(self):
        """``{node: _Status}`` now."""
        with self._lock:
            return dict(self.latest)

    def close(self):
        """Stop spinning and shut the context down."""
        import rclpy
        self._running = False
        self._thread.join(2.0)
        self._executor.shutdown()
        self._node.destroy_node()
        rclpy.try_shutdown(context=self._context)


def _num(status, key):
    if status is None:
        return None
    try:
        return float(status.values[key])
    except (KeyError, ValueError):
        return None


#: The nodes whose diagnostics give an interval's figures (:func:`_sample`).
_INTERVAL_NODES = ('force_sensor', 'drive_sim', 'admittance')


def _rate(now, before, node, key):
    """Count increase per second of ``node``'s ``key`` between two snapshots."""
    a, b = before.get(node), now.get(node)
    if a is None or b is None or b.stamp_ns <= a.stamp_ns:
        return None
    va, vb = _num(a, key), _num(b, key)
    if va is None or vb is None:
        return None
    return (vb - va) / ((b.stamp_ns - a.stamp_ns) * 1e-9)


def _delta(now, before, node, key):
    va, vb = _num(before.get(node), key), _num(now.get(node), key)
    return None if va is None or vb is None else int(vb - va)


def _machine_cpu_s():
    """``(busy, steal)`` CPU time [s] over all cores, from ``/proc/stat`` (None if unreadable).

    Busy is neither idle nor waiting for I/O nor stolen; steal is time the
    hypervisor ran something else while this virtual machine wanted a CPU.
    """
    try:
        fields = [int(v) for v in Path('/proc/stat').read_text().split('\n', 1)[0].split()[1:]]
    except (OSError, ValueError):
        return None
    tick = os.sysconf('SC_CLK_TCK')
    steal = fields[7] if len(fields) > 7 else 0
    busy = sum(fields[:3]) + sum(fields[5:7])
    return busy / tick, steal / tick


def _bag_bytes(bag_dir):
    try:
        return sum(p.stat().st_size for p in Path(bag_dir).glob('*.mcap'))
    except OSError:
        return 0


def _sample(pids, listener, bag_dir, t0_ns, previous):
    """One interval record: RSS, diagnostics rates since ``previous``, bag size."""
    now_ns = time.time_ns()
    snap = listener.snapshot()
    rec = {'t_s': (now_ns - t0_ns) * 1e-9, 'wall_ns': now_ns,
           'rss_mb': {name: (None if r is None else r / 2 ** 20)
                      for name, r in ((n, rss_bytes(p)) for n, p in pids.items())},
           'bag_mb': _bag_bytes(bag_dir) / 2 ** 20, 'diagnostics': snap,
           'cpu_s': {n: cpu_time_s(p) for n, p in pids.items()}, 'machine_s': _machine_cpu_s()}
    if previous is not None:
        span = (now_ns - previous['wall_ns']) * 1e-9
        cpu = [(rec['cpu_s'][n], previous['cpu_s'].get(n)) for n in pids]
        rec['graph_cpu_cores'] = (None if any(a is None or b is None for a, b in cpu)
                                  else sum(a - b for a, b in cpu) / span)
        if rec['machine_s'] is not None and previous['machine_s'] is not None:
            (busy, steal), (busy0, steal0) = rec['machine_s'], previous['machine_s']
            rec['machine_busy_cores'] = (busy - busy0) / span
            rec['steal_cores'] = (steal - steal0) / span
        before = previous['diagnostics']
        rec['sensor_rate_hz'] = _rate(snap, before, 'force_sensor', 'samples')
        rec['drive_rate_hz'] = _rate(snap, before, 'drive_sim', 'steps')
        rec['stale_cycles'] = _delta(snap, before, 'admittance', 'stale_cycles')
        late = [_delta(snap, before, n, 'missed_ticks') for n in ('force_sensor', 'drive_sim')]
        rec['late_ticks'] = None if None in late else sum(late)
        p99 = _num(snap.get('drive_sim'), _DRIVE_P99)
        rec['drive_p99_ms_so_far'] = None if p99 is None else p99 * 1e3
    return rec


def _bag_intervals(bag_dir, bounds_ns):
    """Per interval ``[bounds[i], bounds[i+1])`` of receive time: rates and latency."""
    wanted = (topics.WRENCH, topics.JOINT_STATES, topics.COMMAND)
    times = {t: [] for t in wanted}
    latency = []
    counts = {}
    wrench_stamps, tissue_stamps = set(), set()
    for rec in read_messages(bag_dir):
        counts[rec.topic] = counts.get(rec.topic, 0) + 1
        if rec.topic in times:
            times[rec.topic].append(rec.log_time_ns)
        if rec.topic == topics.COMMAND:
            latency.append(rec.log_time_ns - stamp_ns(rec.data))
        elif rec.topic == topics.WRENCH:
            wrench_stamps.add(stamp_ns(rec.data))
        elif rec.topic == topics.TISSUE:
            tissue_stamps.add(stamp_ns(rec.data))
    arrays = {t: np.asarray(v, dtype=np.int64) for t, v in times.items()}
    command_t = arrays[topics.COMMAND]
    lat_ms = np.asarray(latency, dtype=np.float64) * 1e-6
    out = []
    for a, b in zip(bounds_ns[:-1], bounds_ns[1:]):
        span = (b - a) * 1e-9
        row = {}
        for t, key in ((topics.WRENCH, 'wrench_rate_hz'),
                       (topics.JOINT_STATES, 'joint_states_rate_hz')):
            x = arrays[t]
            # The bag ends with the run: the last interval counts up to its
            # last message (and is left out if that is under half of it).
            end = min(b, int(x[-1]) + 1) if x.size else a
            covered = (end - a) * 1e-9
            row[key] = (int(np.count_nonzero((x >= a) & (x < end))) / covered
                        if covered >= 0.5 * span else None)
        sel = lat_ms[(command_t >= a) & (command_t < b)]
        for q, key in ((50, 'p50_ms'), (99, 'p99_ms'), (99.9, 'p99.9_ms')):
            row[key] = float(np.percentile(sel, q, method='inverted_cdf')) if sel.size else None
        row['max_ms'] = float(sel.max()) if sel.size else None
        out.append(row)
    last = max(tissue_stamps) if tissue_stamps else 0
    lost = sum(1 for t in wrench_stamps if t <= last and t not in tissue_stamps)
    whole = {q: float(np.percentile(lat_ms, q, method='inverted_cdf')) if lat_ms.size else None
             for q in (50, 99, 99.9)}
    return out, counts, lost, whole


def _growth(intervals, name, start):
    first = intervals[start]['rss_mb'].get(name)
    last = intervals[-1]['rss_mb'].get(name)
    return None if first is None or last is None else last - first


def run_soak(config, scenario, out_dir, *, duration_s, interval_s=60.0, shape='container',
             env=None, on_interval=None, axes=None):
    """Run the realtime graph with the recorder for ``duration_s``, sampled every ``interval_s``.

    Parameters
    ----------
    config, scenario : path-like
    out_dir : path-like
        The run directory (``bag/``, ``logs/``), as for ``run_graph``.
    duration_s : float
        Measured graph time: ``duration_s // interval_s`` intervals from the
        first sample (the graph runs :data:`TAIL_S` longer).
    interval_s : float
    shape : {'container', 'processes'}
    env : dict, optional
        Environment of the graph's processes.
    on_interval : callable, optional
        ``on_interval(record)`` with each interval's record as it is taken.
    axes : {3, 5}, optional
        The graph's axes (default: the config file's).

    Returns
    -------
    dict
        ``settings``, ``intervals`` (one record per interval: ``t_s``,
        ``rss_mb`` per process, ``sensor_rate_hz``, ``drive_rate_hz``,
        ``stale_cycles``, ``late_ticks``, ``bag_mb``, and from the bag
        ``wrench_rate_hz``, ``joint_states_rate_hz``, ``p50_ms``, ``p99_ms``,
        ``p99.9_ms``, ``max_ms``), ``summary`` and ``bag``.

    Raises
    ------
    SoakError
        If the graph fails to start or a process ends early.
    """
    if not duration_s > 0 or not interval_s > 0:
        raise ValueError(f'duration_s and interval_s must be > 0, got {duration_s}, {interval_s}')
    out_dir = Path(out_dir)
    bag_dir = out_dir / 'bag'
    started = threading.Event()
    procs = {}
    outcome = {}

    def on_started(p):
        procs.update(p)
        started.set()

    def graph():
        try:
            outcome['result'] = run_graph(
                config, scenario, 'two_dof', 'realtime', out_dir,
                duration_s=duration_s + TAIL_S,
                env=env, on_started=on_started, shape=shape,
                timeout_s=duration_s + 120.0, margin_s=30.0, axes=axes)
        except (GraphError, OSError, ValueError) as exc:
            outcome['error'] = exc
        finally:
            started.set()

    listener = _DiagnosticsListener()
    runner = threading.Thread(target=graph, name='soak_graph', daemon=True)
    intervals = []
    completed = False
    try:
        runner.start()
        started.wait()
        pids = {name: p.pid for name, p in procs.items()}
        # The run starts with the first sample (the sensor's diagnostics say so),
        # once every node an interval's figures come from has been heard: on a
        # slow machine the drive's first diagnostics can come seconds after the
        # sensor's, and an interval without a snapshot to start from has no rate.
        deadline = time.monotonic() + 60.0
        while runner.is_alive() and time.monotonic() < deadline:
            snapshot = listener.snapshot()
            status = snapshot.get('force_sensor')
            if status is not None and (_num(status, 'samples') or 0) > 0 \
                    and all(n in snapshot for n in _INTERVAL_NODES):
                break
            time.sleep(0.05)
        else:
            if runner.is_alive():
                raise SoakError('the graph did not start sampling within 60 s; logs in'
                                f' {out_dir / "logs"}')
        t0_ns = time.time_ns()
        intervals.append(_sample(pids, listener, bag_dir, t0_ns, None))
        count = max(1, int(duration_s / interval_s + 1e-9))
        next_t = time.monotonic() + interval_s
        while runner.is_alive() and len(intervals) <= count:
            dead = {n: p.returncode for n, p in procs.items() if polled(p) is not None}
            if dead and not all(code == 0 for code in dead.values()):
                raise SoakError('graph process(es) ended early: ' + ', '.join(
                    f'{n} (exit {c})' for n, c in dead.items()) + f'; logs in {out_dir / "logs"}')
            if dead:
                break  # the recorder is done: the run ends
            if time.monotonic() >= next_t:
                intervals.append(_sample(pids, listener, bag_dir, t0_ns, intervals[-1]))
                next_t += interval_s
                if on_interval is not None:
                    on_interval(_public(intervals[-1]))
            time.sleep(0.05)
        completed = True
    finally:
        if not completed:  # an error here, or Ctrl-C: stop the graph now
            for p in procs.values():
                if p.poll() is None:
                    p.terminate()
        runner.join()
        listener.close()
    if 'error' in outcome:
        raise SoakError(str(outcome['error']))
    result = outcome['result']
    bad = {n: c for n, c in result.exit_codes.items() if c not in (0, None)}
    if bad:
        raise SoakError('graph process(es) ended badly: ' + ', '.join(
            f'{n} (exit {c})' for n, c in bad.items()) + f'; logs in {out_dir / "logs"}')
    if len(intervals) < 2:
        raise SoakError(f'the run ended before the first {interval_s:g} s interval')
    bounds = [rec['wall_ns'] for rec in intervals]
    rows, counts, lost, whole = _bag_intervals(bag_dir, bounds)
    for rec, row in zip(intervals[1:], rows):
        rec.update(row)
    intervals = [_public(rec) for rec in intervals]
    steady = intervals[1:]
    drive_p99 = None
    if steady and steady[-1].get('drive_p99_ms_so_far') is not None:
        drive_p99 = steady[-1]['drive_p99_ms_so_far']
    names = list(intervals[0]['rss_mb'])
    summary = {
        'rss_growth_mb': {n: _growth(intervals, n, 1) for n in names},
        'rss_growth_from_start_mb': {n: _growth(intervals, n, 0) for n in names},
        'rss_final_mb': {n: intervals[-1]['rss_mb'].get(n) for n in names},
        'first': {k: steady[0].get(k) for k in ('wrench_rate_hz', 'joint_states_rate_hz',
                                                'p50_ms', 'p99_ms', 'p99.9_ms')},
        'last': {k: steady[-1].get(k) for k in ('wrench_rate_hz', 'joint_states_rate_hz',
                                                'p50_ms', 'p99_ms', 'p99.9_ms')},
        'p99_ms_whole_run_bag': whole[99], 'p50_ms_whole_run_bag': whole[50],
        'p99.9_ms_whole_run_bag': whole[99.9],
        'drive_p99_ms_whole_run': drive_p99,
        'graph_cpu_cores': _mean(r.get('graph_cpu_cores') for r in steady),
        'machine_busy_cores': _mean(r.get('machine_busy_cores') for r in steady),
        'steal_cores': _mean(r.get('steal_cores') for r in steady),
        'stale_cycles': sum(r.get('stale_cycles') or 0 for r in steady),
        'late_ticks': sum(r.get('late_ticks') or 0 for r in steady),
        'lost_samples': lost,
        'bag_mb': _bag_bytes(bag_dir) / 2 ** 20,
        'bag_mb_per_min': (intervals[-1]['bag_mb'] - intervals[0]['bag_mb'])
        / max(intervals[-1]['t_s'] - intervals[0]['t_s'], 1e-9) * 60.0,
        'steady_wall_s': result.steady_wall_s,
    }
    return {
        'settings': {'duration_s': duration_s, 'interval_s': interval_s, 'shape': shape,
                     'processes': {n: p for n, p in pids.items()}},
        'intervals': intervals, 'summary': summary,
        'bag': {'path': str(bag_dir), 'message_counts': counts,
                'samples': result.num_samples},
    }


def _mean(values):
    values = [v for v in values if v is not None]
    return sum(values) / len(values) if values else None


def _public(rec):
    return {k: v for k, v in rec.items() if k not in ('diagnostics', 'wall_ns', 'cpu_s',
                                                      'machine_s')}


def _f(value, digits=1, width=7):
    return f'{"-":>{width}s}' if value is None else f'{value:{width}.{digits}f}'


def format_interval(rec):
    """Return one line for an interval as it is taken (figures from ``/diagnostics``)."""
    rss = ', '.join(f'{n} {v:.1f}' for n, v in rec['rss_mb'].items() if v is not None)
    return (f't {rec["t_s"]:7.1f} s  sensor {_f(rec.get("sensor_rate_hz"))} Hz'
            f'  drive {_f(rec.get("drive_rate_hz"))} Hz  stale {rec.get("stale_cycles")}'
            f'  late ticks {rec.get("late_ticks")}'
            f'  p99 so far {_f(rec.get("drive_p99_ms_so_far"), 3, 6)} ms'
            f'  CPU graph {_f(rec.get("graph_cpu_cores"), 2, 4)} machine'
            f' {_f(rec.get("machine_busy_cores"), 2, 4)} steal'
            f' {_f(rec.get("steal_cores"), 2, 4)} cores'
            f'  bag {rec["bag_mb"]:7.1f} MB  RSS MB: {rss}')


def format_soak(result):
    """Return the interval table (with the bag's per-interval figures) and the summary."""
    s = result['summary']
    settings = result['settings']
    names = list(s['rss_growth_mb'])
    lines = [f"chisel soak: {settings['duration_s']:g} s realtime graph with the recorder,"
             f" {settings['shape']} shape, intervals of {settings['interval_s']:g} s",
             f"{'t [s]':>7s} {'wrench Hz':>9s} {'joints Hz':>9s} {'p50 ms':>7s} {'p99 ms':>7s}"
             f" {'p99.9':>7s} {'max ms':>7s} {'stale':>5s} {'late':>5s} {'graph':>5s}"
             f" {'all':>5s} {'steal':>5s} {'bag MB':>7s}  "
             + '  '.join(f'{n[:12]:>12s}' for n in names)]
    for rec in result['intervals'][1:]:
        lines.append(
            f"{rec['t_s']:7.1f} {_f(rec.get('wrench_rate_hz'), 1, 9)}"
            f" {_f(rec.get('joint_states_rate_hz'), 1, 9)} {_f(rec.get('p50_ms'), 3)}"
            f" {_f(rec.get('p99_ms'), 3)} {_f(rec.get('p99.9_ms'), 3)} {_f(rec.get('max_ms'), 3)}"
            f" {rec.get('stale_cycles')!s:>5s} {rec.get('late_ticks')!s:>5s}"
            f" {_f(rec.get('graph_cpu_cores'), 2, 5)} {_f(rec.get('machine_busy_cores'), 2, 5)}"
            f" {_f(rec.get('steal_cores'), 2, 5)} {rec['bag_mb']:7.1f}  "
            + '  '.join(_f(rec['rss_mb'].get(n), 1, 12) for n in names))
    lines.append('RSS growth after the first interval [MB] (goal < 10): ' + ', '.join(
        f'{n} {_f(v, 2, 0)}' for n, v in s['rss_growth_mb'].items())
        + '; from the first sample: ' + ', '.join(
        f'{n} {_f(v, 2, 0)}' for n, v in s['rss_growth_from_start_mb'].items()))
    first, last = s['first'], s['last']
    lines.append(f"first vs last interval: wrench {_f(first['wrench_rate_hz'], 1, 0)} ->"
                 f" {_f(last['wrench_rate_hz'], 1, 0)} Hz, joint states"
                 f" {_f(first['joint_states_rate_hz'], 1, 0)} ->"
                 f" {_f(last['joint_states_rate_hz'], 1, 0)} Hz, p99"
                 f" {_f(first['p99_ms'], 3, 0)} -> {_f(last['p99_ms'], 3, 0)} ms")
    lines.append(f"whole run: sensor sample -> command p50 {_f(s['p50_ms_whole_run_bag'], 3, 0)}"
                 f" ms, p99 {_f(s['p99_ms_whole_run_bag'], 3, 0)} ms, p99.9"
                 f" {_f(s['p99.9_ms_whole_run_bag'], 3, 0)} ms (bag, received by the recorder);"
                 f" the drive's p99 (applied) {_f(s['drive_p99_ms_whole_run'], 3, 0)} ms")
    lines.append(f"CPU: the graph {_f(s.get('graph_cpu_cores'), 2, 0)} core, the whole machine"
                 f" {_f(s.get('machine_busy_cores'), 2, 0)} cores busy, stolen by the"
                 f" hypervisor {_f(s.get('steal_cores'), 2, 0)} (means; columns graph, all,"
                 " steal)")
    lines.append(f"stale cycles {s['stale_cycles']}, late timer ticks {s['late_ticks']},"
                 f" lost samples {s['lost_samples']}; bag {s['bag_mb']:.1f} MB"
                 f" ({s['bag_mb_per_min']:.1f} MB/min) at {result['bag']['path']}")
    return '\n'.join(lines)
