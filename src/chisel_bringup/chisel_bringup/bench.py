"""``chisel bench``: the realtime graph beside its floor, and lock-step speed.

One bench run is three graph runs of the same length on the same machine:

floor
    The bare chain of the run's shape (``--shape``): ``container --floor``,
    one process, or one ``container --floor --nodes NODE`` per node for the
    processes shape (the same names, topics, types, QoS, serialized messages,
    executor and control loop as that shape's graph; no computation, no
    recording), chisel_bringup.floor and chisel_bringup.floor_run. Each shape
    is compared with its own floor.
realtime
    The graph in realtime with the recorder, two-DOF control, on the scenario
    (past its end the operator has let go).
lockstep
    The same scenario and length in lock-step: steps per second, and the
    reference the realtime run's outcome (blows, split, per-phase errors) is
    compared with.

With ``netns`` (``chisel bench --netns``) all three run split over the two
network namespaces of a :class:`~chisel_bringup.netns.NetnsPair` (the floor
split the same way, so the ratio compares like with like), and each run
reports the bytes that crossed the veth.

live (``chisel bench --live``)
    The realtime run once more, with the live view's ``foxglove_bridge``
    beside the recorder (chisel_bringup.live) and one client
    (chisel_bringup.live_client, its own process) subscribed to every topic:
    its figures as realtime's, what the client received, and
    ``bridge_cpu_cores_added``, the graph's CPU with the bridge minus without
    (the two runs' ``cpu_cores``; the client's own CPU is reported apart).

compute
    In-process, ROS-free (:func:`chisel_analysis.compute_bench.compute_figures`):
    one cycle's model + law + drive with five axes, compiled and Python, and
    the simulator's realtime factor, both on the scenario
    (``compute_us_per_cycle``, ``sim_realtime_factor``).

Figures are medians over runs (``median_figures``). Timing figures are
benchmark output, never test assertions (docs/results.md says why).
Computing here; :func:`format_bench` presents.
"""

import json
import os
import signal
import socket
import statistics
import subprocess
import sys

from chisel_analysis.analysis import compare

from chisel_common import topics

from .floor_run import run_floor
from .live import LIVE_TOPICS

__all__ = ['TARGETS', 'COMPUTE_KEYS', 'LiveClientError', 'run_bench_once', 'median_figures',
           'format_bench']

#: The in-process compute figures of a bench run (chisel_analysis.compute_bench).
COMPUTE_KEYS = ('compute_us_per_cycle', 'sim_realtime_factor')

#: The realtime goals (docs/design.md, "Acceptance figures"): key -> (limit, text).
TARGETS = {
    'latency_p99_ms': (1.0, '< 1 ms'),
    'latency_p99.9_ms': (2.0, '< 2 ms'),
    'stale_percent': (0.1, '< 0.1 %'),
    'lost_samples': (0, '0'),
    'late_tick_percent': (0.1, '< 0.1 %'),
    'cpu_cores': (1.0, '<= 1 core'),
}

_BUSY = 'while True:\n    pass\n'


class LiveClientError(RuntimeError):
    """The ``--live`` run's client failed (one line: its exit code and error)."""


def _die_with_parent():
    import ctypes
    # PR_SET_PDEATHSIG: the busy process is killed when the bench goes, however
    # it goes (a SIGTERM skips the bench's own clean-up).
    ctypes.CDLL(None).prctl(1, signal.SIGKILL)


def _start_load(n):
    """Start ``n`` busy processes at normal priority (a loaded machine)."""
    return [subprocess.Popen([sys.executable, '-c', _BUSY], start_new_session=True,
                             preexec_fn=_die_with_parent) for _ in range(n)]


def _stop_load(procs):
    for proc in procs:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def _split_blow(analysis):
    """1-based index of the blow that split the tissue, or None."""
    events = analysis.events
    if events.split_s is None:
        return None
    for i, blow in enumerate(events.blows, 1):
        if abs(blow['end_s'] - events.split_s) < 1e-6:
            return i
    return None


def _ms(latency_s):
    return {f'{k}_ms': v * 1e3 for k, v in latency_s.items()}


def _realtime_figures(result, timing):
    cpu = dict(result.steady_cpu_s)
    wall = result.steady_wall_s or 1e-9
    samples = timing.sensor_samples or 1
    late = timing.missed_sensor_ticks + timing.missed_drive_ticks
    lat = _ms(timing.latency_s)
    return {
        'latency_p50_ms': lat.get('p50_ms'), 'latency_p99_ms': lat.get('p99_ms'),
        'latency_p99.9_ms': lat.get('p99.9_ms'), 'latency_max_ms': lat.get('max_ms'),
        'stale_percent': 100.0 * timing.stale_cycles / samples,
        'lost_samples': timing.lost_samples, 'sensor_samples': timing.sensor_samples,
        'late_tick_percent': 100.0 * late / (2 * samples),
        'cpu_cores': sum(cpu.values()) / wall, 'cpu_s_per_process': cpu,
        'wall_s': result.steady_wall_s,
    }


def _floor_figures(floor):
    sensor = floor.reports.get('force_sensor', {})
    drive = floor.reports.get('drive_sim', {})
    model = floor.reports.get('virtual_model', {})
    samples = sensor.get('samples', 0) or 1
    lat = _ms(drive.get('latency_s', {}))
    late = sensor.get('late_ticks', 0) + drive.get('late_ticks', 0)
    wall = floor.steady_wall_s or 1e-9
    return {
        'latency_p50_ms': lat.get('p50_ms'), 'latency_p99_ms': lat.get('p99_ms'),
        'latency_p99.9_ms': lat.get('p99.9_ms'), 'latency_max_ms': lat.get('max_ms'),
        # The floor has no watchdog: a sample whose command never came is its stale cycle.
        'stale_percent': 100.0 * max(0, samples - drive.get('commands', 0)) / samples,
        'lost_samples': max(0, samples - model.get('cycles', 0)),
        'sensor_samples': sensor.get('samples', 0),
        'late_tick_percent': 100.0 * late / (2 * samples),
        'cpu_cores': floor.steady_cpu_s / wall,
        'cpu_s_per_process': dict(floor.steady_cpu_s_per_process),
        'wall_s': floor.steady_wall_s,
    }


def _outcome(realtime, lockstep):
    ratios = compare(lockstep, realtime)
    return {
        'split_blow': _split_blow(realtime), 'lockstep_split_blow': _split_blow(lockstep),
        'blows': len(realtime.events.blows), 'lockstep_blows': len(lockstep.events.blows),
        # realtime / lock-step RMS error per phase, chiseling axis.
        'phase_error_ratio': ratios,
        'largest_phase_error_change_percent': max(
            (100.0 * abs(r - 1.0) for phase in ratios.values() for r in phase.values()
             if r is not None), default=None),
    }


def _link_figures(link):
    """``{side: {rx_bytes, tx_bytes, ...}}`` of a run's veth counters (two hosts)."""
    return {side: dict(vars(counters)) for side, counters in link.items()} or None


def _free_port():
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


def _start_client(port, duration_s):
    """Start the one live client (it connects once the bridge is up, leaves when it stops)."""
    return subprocess.Popen([sys.executable, '-m', 'chisel_bringup.live_client',
                             f'ws://127.0.0.1:{port}', str(duration_s + 120.0), '--wait',
                             '120'], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, preexec_fn=_die_with_parent)


def _client_summary(proc):
    """Return the client's JSON summary and its CPU seconds (``wait4``: its own rusage)."""
    out, err = proc.stdout.read(), proc.stderr.read()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0 or not out.strip():
        raise LiveClientError(f'live client: exit {proc.returncode}: {err.strip()}')
    return json.loads(out), usage.ru_utime + usage.ru_stime


def _live_figures(result, timing, summary, client_cpu_s, without):
    """Return the realtime figures with the bridge, the client's counts, the CPU added."""
    figures = _realtime_figures(result, timing)
    received = {}
    for topic, entry in summary['topics'].items():
        span_s = (entry['last_ns'] - entry['first_ns']) * 1e-9
        received[topic] = {'messages': entry['messages'], 'bytes': entry['bytes'],
                           'rate_hz': (entry['messages'] - 1) / span_s if span_s > 0 else None}
    samples = timing.sensor_samples or 1
    wrench = received.get(topics.WRENCH, {}).get('messages', 0)
    figures['client'] = {
        'channels': sorted(ch['topic'] for ch in summary['channels']),
        'subscribed_all': sorted(ch['topic'] for ch in summary['channels'])
        == sorted(LIVE_TOPICS),
        'topics': received, 'cpu_s': client_cpu_s,
        # Of the sensor's samples, the share whose wrench reached the client.
        'received_percent': 100.0 * wrench / samples,
    }
    figures['bridge_cpu_cores_added'] = figures['cpu_cores'] - without['cpu_cores']
    return figures


def run_bench_once(config, scenario, out_dir, *, duration_s, load, period_s, shape,
                   summarize, netns=None, axes=None, device=None, live=False):
    """One floor, one realtime and one lock-step run; return their figures.

    ``summarize`` is the CLI's ``run_and_summarize`` (runs the graph, reads
    the bag back). ``netns``: a created
    :class:`~chisel_bringup.netns.NetnsPair`, for two hosts. ``axes``: the
    graph's axes (default: the config file's); the floor relays three-axis
    messages either way (its bytes differ by 16 per message). ``device``: a
    device file for the realtime and lock-step runs (the floor has no device).
    ``live``: the realtime run once more with the live view and one client
    (the module's "live").
    """
    # numba (about 0.8 s to import): not at the top, `chisel --help` imports this module.
    from chisel_analysis.compute_bench import compute_figures

    extra = None
    if period_s is not None:
        extra = {node: {'control_period_s': period_s} for node in
                 ('force_sensor', 'virtual_model', 'admittance', 'drive_sim')}
    busy = _start_load(load)
    try:
        floor = run_floor(duration_s, out_dir / 'floor', period_s=period_s or 0.001,
                          netns=netns, shape=shape)
        rt, rt_analysis, timing = summarize(config, scenario, 'two_dof', 'realtime',
                                            out_dir / 'realtime', duration_s, shape=shape,
                                            extra_params=extra, netns=netns, axes=axes,
                                            device=device)
        if live:
            port = _free_port()
            client = _start_client(port, duration_s)
            try:
                rt_live, _, timing_live = summarize(
                    config, scenario, 'two_dof', 'realtime', out_dir / 'live', duration_s,
                    shape=shape, extra_params=extra, netns=netns, axes=axes, device=device,
                    live_port=port)
            except BaseException:
                os.killpg(client.pid, signal.SIGKILL)
                client.wait()
                raise
            summary, client_cpu_s = _client_summary(client)
    finally:
        _stop_load(busy)
    ls, ls_analysis, _ = summarize(config, scenario, 'two_dof', 'lockstep',
                                   out_dir / 'lockstep', duration_s, extra_params=extra,
                                   netns=netns, axes=axes, device=device)
    realtime = _realtime_figures(rt, timing)
    realtime['control_period_s'] = period_s or 0.001
    realtime['outcome'] = _outcome(rt_analysis, ls_analysis)
    floor_figures = _floor_figures(floor)
    lockstep = {'steps': ls.num_samples, 'stepping_s': ls.run_time_s,
                'steps_per_s': ls.num_samples / ls.run_time_s if ls.run_time_s else None,
                'cpu_s_per_process': dict(ls.steady_cpu_s)}
    if netns is not None:
        for figures, run in ((realtime, rt), (floor_figures, floor), (lockstep, ls)):
            figures['link'] = _link_figures(run.link)
    figures = {'realtime': realtime, 'floor': floor_figures, 'lockstep': lockstep}
    if live:
        figures['live'] = _live_figures(rt_live, timing_live, summary, client_cpu_s, realtime)
    figures.update(compute_figures(config, scenario, axes=5))
    return figures


def _median(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def median_figures(runs):
    """Medians over runs of every numeric figure (same nested keys as one run)."""
    def merge(items):
        items = [item for item in items if item is not None]
        if not items:
            return None
        first = items[0]
        if isinstance(first, dict):
            keys = dict.fromkeys(k for item in items for k in item)
            return {k: merge([item.get(k) for item in items]) for k in keys}
        if isinstance(first, bool) or not isinstance(first, (int, float)):
            return first
        return _median(items)
    keys = ('realtime', 'floor', 'lockstep') + tuple(
        k for k in ('live',) + COMPUTE_KEYS if any(k in run for run in runs))
    return {key: merge([run.get(key) for run in runs]) for key in keys}


def _fmt(value, digits=3):
    return '-' if value is None else f'{value:.{digits}f}'


def _hosts(settings):
    if not settings.get('netns'):
        return ''
    delay = settings.get('netem_delay_ms')
    return (', two hosts (network namespaces, veth'
            + (f', netem delay {delay:g} ms each way' if delay else '') + ')')


def format_bench(figures):
    """Return the bench table as text."""
    rt, fl, lk = figures['realtime'], figures['floor'], figures['lockstep']
    compute = _compute_lines(figures) + _live_lines(figures.get('live'))
    settings = figures.get('settings', {})
    lines = [f"chisel bench: median of {settings.get('repeat', 1)} runs of"
             f" {settings.get('duration_s', 0):g} s, {settings.get('shape', '')} shape,"
             f" control period {rt.get('control_period_s', 0.001) * 1e3:g} ms,"
             f" {settings.get('axes', 3)} axes,"
             f" {settings.get('load', 0)} busy background processes" + _hosts(settings),
             f"{'figure':34s} {'target':>10s} {'realtime':>10s} {'floor':>10s} {'ratio':>7s}"]
    rows = [('sensor sample -> command applied p50 [ms]', 'latency_p50_ms'),
            ('p99 [ms]', 'latency_p99_ms'), ('p99.9 [ms]', 'latency_p99.9_ms'),
            ('max [ms]', 'latency_max_ms'), ('stale cycles [%]', 'stale_percent'),
            ('lost samples', 'lost_samples'), ('late timer ticks [%]', 'late_tick_percent'),
            ('CPU [cores]', 'cpu_cores')]
    for label, key in rows:
        target = TARGETS.get(key, (None, ''))[1]
        a, b = rt.get(key), fl.get(key)
        ratio = a / b if a is not None and b else None
        lines.append(f'{label:34s} {target:>10s} {_fmt(a):>10s} {_fmt(b):>10s}'
                     f' {_fmt(ratio, 2):>7s}')
    for label, figures in (('realtime', rt), ('floor', fl), ('lock-step', lk)):
        link = figures.get('link')
        if link:
            a, b = sorted(link)
            lines.append(f'  veth bytes, {label}: operator -> device {link[a]["tx_bytes"]:.0f},'
                         f' device -> operator {link[b]["tx_bytes"]:.0f}')
    for label, figures in (('realtime', rt), ('floor', fl)):
        cpu = ', '.join(f'{n} {c:.2f}' for n, c in
                        (figures.get('cpu_s_per_process') or {}).items())
        lines.append(f'  {label} CPU s per process over {_fmt(figures.get("wall_s"), 2)} s:'
                     f' {cpu}')
    out = rt.get('outcome') or {}
    lines.append(f"outcome: realtime split on blow {out.get('split_blow')} of"
                 f" {out.get('blows')}, lock-step on blow {out.get('lockstep_split_blow')} of"
                 f" {out.get('lockstep_blows')}; largest per-phase RMS error change vs"
                 f" lock-step {_fmt(out.get('largest_phase_error_change_percent'), 1)} %")
    for phase, r in (out.get('phase_error_ratio') or {}).items():
        lines.append(f"  {phase:12s} position {_fmt(r.get('position_rms_ratio'))}"
                     f"  velocity {_fmt(r.get('velocity_rms_ratio'))}  (realtime / lock-step)")
    lines.append(f"lock-step: {lk.get('steps')} steps in {_fmt(lk.get('stepping_s'), 2)} s,"
                 f" {_fmt(lk.get('steps_per_s'), 0)} steps/s (target >= 5000; real time is"
                 f" {1.0 / rt.get('control_period_s', 0.001):.0f})")
    lines.extend(compute)
    return '\n'.join(lines)


def _live_lines(live):
    """Return the ``--live`` lines: the bridge's CPU, the loop with it, what the client got."""
    if not live:
        return []
    client = live.get('client') or {}
    rates = [t.get('rate_hz') for t in (client.get('topics') or {}).values()]
    rates = [r for r in rates if r is not None]
    cpu = ', '.join(f'{n} {c:.2f}' for n, c in (live.get('cpu_s_per_process') or {}).items())
    return [
        f"live view (foxglove_bridge + 1 client on {len(client.get('channels') or [])}"
        f" topics): CPU the bridge adds {_fmt(live.get('bridge_cpu_cores_added'))} cores"
        f" (graph {_fmt(live.get('cpu_cores'))} with it; client's own"
        f" {_fmt(client.get('cpu_s'), 2)} s)",
        f"  with the bridge: p99 {_fmt(live.get('latency_p99_ms'))} ms, p99.9"
        f" {_fmt(live.get('latency_p99.9_ms'))} ms, stale {_fmt(live.get('stale_percent'))} %,"
        f" lost {live.get('lost_samples')}, late ticks {_fmt(live.get('late_tick_percent'))} %;"
        f" CPU s per process: {cpu}",
        f"  client received {_fmt(client.get('received_percent'), 1)} % of the wrenches,"
        f" {_fmt(min(rates) if rates else None, 0)}-{_fmt(max(rates) if rates else None, 0)}"
        f" messages/s per topic"]


def _compute_lines(figures):
    cycle, speed = figures.get('compute_us_per_cycle'), figures.get('sim_realtime_factor')
    lines = []
    if cycle:
        lines.append(f"compute per cycle (model + law + drive, {cycle.get('axes')} axes) [us]:"
                     f" compiled median {_fmt(cycle.get('compiled_median'), 2)}"
                     f" p99 {_fmt(cycle.get('compiled_p99'), 2)},"
                     f" Python median {_fmt(cycle.get('python_median'), 2)}"
                     f" p99 {_fmt(cycle.get('python_p99'), 2)},"
                     f" Python / compiled {_fmt(cycle.get('ratio_median'), 1)}")
    if speed:
        lines.append(f"simulator realtime factor ({speed.get('axes')} axes): compiled"
                     f" {_fmt(speed.get('compiled'), 1)}, Python {_fmt(speed.get('python'), 1)},"
                     f" compiled / Python {_fmt(speed.get('ratio'), 1)}")
    for figure in (cycle, speed):
        if figure and figure.get('compiled_unavailable'):
            lines.append(f"  compiled cycle unavailable: {figure['compiled_unavailable']}")
            break
    return lines
