"""``chisel evaluate``: every member of a scenario family with each controller, scored.

Computing and writing only (no matplotlib; the heat map is
:func:`chisel_analysis.plot_scorecard.plot_scorecard`). Each member runs
in-process (:class:`~chisel_analysis.simulator.Simulation` with the member's
:class:`~chisel_force_sensor.operator.HandOperator`, no bag), on a Dask
cluster (``dask.distributed``: a local one of worker processes, or a running
scheduler's) in batches of runs, or here in order. A run that raises is listed
in the scorecard's ``failed``, its member left out of the tables. The
figures are those of :mod:`chisel_analysis.analysis` on the chiseling axis:
per phase (movement, contact, chiseling, after split, and the whole run) the
RMS and max of ``|x_ref - x_d|`` and ``|v_ref - v_d|``, the ratio of each
controller's RMS to the conventional controller's on the same member and phase
(below 1: tracks closer), the blows and the split time.

Outputs in the output directory: ``scorecard.json``, ``scorecard.csv`` (one
row per member x controller x phase), ``scorecard.md`` (summary and full
table), ``scorecard.png`` (heat map) and ``members/NAME.yaml`` (each member as
a plain operator scenario, for ``chisel sim --scenario``).
"""

import contextlib
import csv
import io
import json
import logging
import statistics
import sys
import time

import yaml

from chisel_force_sensor.operator import operator_from_dict

from .analysis import PHASES, analyze

__all__ = ['evaluate_family', 'run_member', 'run_batch', 'batch_size', 'dask_client',
           'local_client', 'SchedulerError', 'summarize', 'scorecard_markdown',
           'summarize_devices', 'write_scorecard', 'devices_markdown', 'progress_line',
           'SCORE_PHASES', 'CSV_FIELDS']

SCORE_PHASES = ('run',) + PHASES

CSV_FIELDS = ('member', 'controller', 'phase', 'duration_s', 'position_rms_mm',
              'position_max_mm', 'velocity_rms_mm_s', 'velocity_max_mm_s',
              'position_rms_ratio', 'velocity_rms_ratio', 'blows', 'split_s')


def run_member(task):
    """Simulate one member with one controller; return its figures (a plain dict).

    Parameters
    ----------
    task : tuple
        ``(config, name, document, controller)``; ``config`` from
        :func:`chisel_analysis.config.load_config`, ``document`` the member's
        scenario.
    """
    # The simulator imports numba (about 0.8 s): not at the top, `chisel --help`
    # imports this module.
    from .simulator import Simulation

    config, name, document, controller = task
    config = {node: dict(p) for node, p in config.items()}
    config['admittance']['controller'] = controller
    dt = config['drive_sim']['control_period_s']
    run = Simulation(config).run(operator_from_dict(document, dt, source=name))
    result = analyze(run)
    axis = result.chiseling_axis
    phases = {}
    for phase in SCORE_PHASES:
        fig = result.figures.get(phase)
        if fig is None:
            continue
        phases[phase] = {'duration_s': fig.duration_s,
                         'position_rms_m': fig.position_rms_m[axis],
                         'position_max_m': fig.position_max_m[axis],
                         'velocity_rms_m_s': fig.velocity_rms_m_s[axis],
                         'velocity_max_m_s': fig.velocity_max_m_s[axis]}
    return {'member': name, 'controller': controller,
            'blows': len(result.events.blows),
            'blow_peaks_n': [b['peak_n'] for b in result.events.blows],
            'split_s': result.events.split_s, 'phases': phases}


def _ratio(num, den):
    if num is None or den is None:
        return None
    return float(num / den) if den > 0.0 else None


#: Runs per Dask task at most: a task of ~20 s keeps the progress line moving and
#: bounds the work a worker that dies takes with it (the task is run again).
MAX_BATCH = 32

#: Tasks per worker at least, so that a slow batch (a long member, a loaded
#: core) leaves the others work to take instead of idling at the end.
BATCHES_PER_WORKER = 4

#: Re-runs of a Dask task that raises outside a run (a run that raises is a
#: failed run, not retried: the simulation is deterministic).
RETRIES = 2

#: Deaths of workers running one task that a local cluster's scheduler allows:
#: the task is run again on another worker, and after this many deaths reported
#: failed (``KilledWorker``). A ``--scheduler`` cluster has its own
#: ``distributed.scheduler.allowed-failures`` (Dask's default: 3).
WORKER_DEATHS = 3


class SchedulerError(OSError):
    """No Dask scheduler answers at the address given."""


def batch_size(runs, workers):
    """Return how many runs one Dask task carries.

    ``runs / (BATCHES_PER_WORKER * workers)`` rounded up, between 1 and
    :data:`MAX_BATCH`: each worker gets several tasks (load balance), and no task
    is so long that progress stalls or a lost worker costs much. A run takes
    0.5-0.7 s against ~1 ms of Dask overhead per task, so the bound is not overhead.
    """
    per = -(-runs // (BATCHES_PER_WORKER * max(1, workers)))
    return max(1, min(MAX_BATCH, per))


def run_batch(config, tasks, run=run_member):
    """Run ``tasks`` (``[(name, document, controller), ...]``) with ``config``.

    Returns one dict per task, in order: the figures of ``run``, or
    ``{'member', 'controller', 'error'}`` with the one-line error of a run that
    raised, so that one bad member does not take its batch down.
    """
    out = []
    for name, document, controller in tasks:
        try:
            out.append(run((config, name, document, controller)))
        except Exception as exc:  # any error of a run is reported, not raised
            out.append(_failure(name, controller, exc))
    return out


def _failure(name, controller, exc):
    text = ' '.join(str(exc).split())
    return {'member': name, 'controller': controller,
            'error': f'{type(exc).__name__}: {text}' if text else type(exc).__name__}


def local_client(workers):
    """Return a ``dask.distributed`` client of a new local cluster of ``workers`` processes.

    One thread per worker (the runs are pure Python and hold the GIL); the
    scheduler's HTTP server on a free port (``:0``), so that two clusters on one
    host do not contend for 8787 (no dashboard page: bokeh is not installed).
    Closing the client does not close the cluster: close both, or use
    :func:`dask_client`.
    """
    # dask and distributed are heavy (about 1 s to import): only a parallel
    # evaluate needs them, so they are imported here and not by `chisel --help`.
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({'distributed.scheduler.allowed-failures': WORKER_DEATHS}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=':0', silence_logs=logging.ERROR)
    return Client(cluster)


@contextlib.contextmanager
def dask_client(workers, scheduler=None, timeout_s=5.0):
    """Context manager: a client of ``scheduler`` (an address) or of a new local cluster.

    Parameters
    ----------
    workers : int
        Worker processes of the local cluster (when ``scheduler`` is None).
    scheduler : str, optional
        ``tcp://host:port`` of a running scheduler whose workers have this
        workspace installed.
    timeout_s : float
        How long to try to reach ``scheduler``; then :class:`SchedulerError`.

    Yields
    ------
    distributed.Client
        Closed on exit, with the local cluster it started.
    """
    if scheduler is None:
        client = local_client(workers)
    else:
        from distributed import Client  # heavy, see local_client

        try:
            client = Client(scheduler, timeout=timeout_s)
        except (OSError, TimeoutError) as exc:
            raise SchedulerError(f'no Dask scheduler answers at {scheduler} within'
                                 f' {timeout_s:g} s ({type(exc).__name__})') from None
    cluster = client.cluster if scheduler is None else None
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _run_dask(client, config, tasks, progress_one, run):
    from distributed import as_completed  # heavy, see local_client

    workers = max(1, len(client.scheduler_info(n_workers=-1)['workers']))
    size = batch_size(len(tasks), workers)
    batches = [tasks[i:i + size] for i in range(0, len(tasks), size)]
    # The config goes with each task (tens of kB, a hundred tasks for a thousand
    # members): Client.scatter(..., broadcast=True) hung the client on a reused
    # local cluster (test_evaluate_dask, a fresh clone's run and one here).
    futures = {client.submit(run_batch, config, batch, run, retries=RETRIES,
                             pure=False): batch for batch in batches}
    for future in as_completed(futures):
        try:
            results = future.result()
        except Exception as exc:  # a task that failed RETRIES times, or a KilledWorker
            results = [_failure(name, c, exc) for name, _, c in futures[future]]
        for result in results:
            progress_one(result)
        future.release()
    return workers, size


def evaluate_family(config, members, controllers, jobs=2, progress=None, client=None,
                    run=run_member):
    """Run every member with every controller; return the scorecard document.

    Parameters
    ----------
    config : dict
        From :func:`chisel_analysis.config.load_config`.
    members : list
        ``[(name, params, document), ...]`` from
        :meth:`chisel_force_sensor.family.Family.members`.
    controllers : sequence of str
    jobs : int
        Worker processes of a local Dask cluster started for this call (1: run
        here, in order); ignored when ``client`` is given.
    progress : callable, optional
        ``progress(done, total, last_result, elapsed_s)`` after each run.
    client : dask.distributed.Client, optional
        Run on its cluster, in batches of :func:`batch_size` runs.
    run : callable
        Runs one ``(config, name, document, controller)`` task
        (:func:`run_member`); on Dask it must be importable by the workers.

    Returns
    -------
    dict
        ``members`` (those whose every run succeeded), ``failed`` (``[{'member',
        'controller', 'error'}]``, one line each; their member is left out of the
        tables), ``wall_s``, ``jobs`` (workers), ``batch`` (runs per task),
        ``runs`` and ``summary``.
    """
    tasks = [(name, doc, c) for name, _, doc in members for c in controllers]
    results = {}
    t0 = time.perf_counter()

    def record(result):
        results[(result['member'], result['controller'])] = result
        if progress is not None:
            progress(len(results), len(tasks), result, time.perf_counter() - t0)

    if client is None and jobs <= 1:
        workers, size = 1, 1
        for task in tasks:
            record(run_batch(config, [task], run)[0])
    elif client is None:
        with dask_client(jobs) as own:
            workers, size = _run_dask(own, config, tasks, record, run)
    else:
        workers, size = _run_dask(client, config, tasks, record, run)
    wall = time.perf_counter() - t0
    failed = [{k: r[k] for k in ('member', 'controller', 'error')}
              for r in (results[(name, c)] for name, _, c in tasks) if 'error' in r]
    broken = {f['member'] for f in failed}
    out_members = []
    for name, params, _ in members:
        if name in broken:
            continue
        runs = {c: results[(name, c)] for c in controllers}
        base = runs.get('conventional')
        for c, r in runs.items():
            for phase, fig in r['phases'].items():
                ref = base['phases'].get(phase) if base else None
                fig['position_rms_ratio'] = _ratio(fig['position_rms_m'],
                                                   ref and ref['position_rms_m'])
                fig['velocity_rms_ratio'] = _ratio(fig['velocity_rms_m_s'],
                                                   ref and ref['velocity_rms_m_s'])
        out_members.append({'name': name, 'params': params,
                            'runs': {c: {k: v for k, v in r.items()
                                         if k not in ('member', 'controller')}
                                     for c, r in runs.items()}})
    doc = {'controllers': list(controllers), 'members': out_members, 'failed': failed,
           'wall_s': wall, 'jobs': workers, 'batch': size, 'runs': len(tasks)}
    doc['summary'] = summarize(doc)
    return doc


#: Phases shorter than this are left out of :func:`summarize` (still in the table):
#: a tissue that splits on the first blow has a chiseling phase of the blow's
#: few milliseconds, and a ratio over three samples says nothing.
MIN_PHASE_S = 0.05


def _ratio_statistics(pairs):
    """Wins, losses, median, best and worst of ``[(ratio, label), ...]``; and the worst's label.

    A ratio below 1 is a win (the controller tracks closer than its reference).
    """
    ratios = [r for r, _ in pairs]
    worst = max(pairs)
    return {'wins': sum(r < 1.0 for r in ratios), 'losses': sum(r > 1.0 for r in ratios),
            'median_ratio': statistics.median(ratios), 'best_ratio': min(ratios),
            'worst_ratio': worst[0]}, worst[1]


def summarize(doc):
    """Per phase and controller: members won and lost against conventional, median ratio.

    Phases shorter than :data:`MIN_PHASE_S` in either run are counted as ``short``
    and left out of the wins, losses and ratios.
    """
    summary = {}
    for c in doc['controllers']:
        if c == 'conventional' or 'conventional' not in doc['controllers']:
            continue
        per_phase = {}
        for phase in SCORE_PHASES:
            entry = {}
            for kind in ('position', 'velocity'):
                pairs, short = [], 0
                for m in doc['members']:
                    mine = m['runs'][c]['phases'].get(phase)
                    base = m['runs']['conventional']['phases'].get(phase)
                    if mine is None or base is None or mine[f'{kind}_rms_ratio'] is None:
                        continue
                    if min(mine['duration_s'], base['duration_s']) < MIN_PHASE_S:
                        short += 1
                        continue
                    pairs.append((mine[f'{kind}_rms_ratio'], m['name']))
                if not pairs:
                    continue
                figures, worst = _ratio_statistics(pairs)
                entry[kind] = {'members': len(pairs), 'short': short, **figures,
                               'worst_member': worst}
            if entry:
                per_phase[phase] = entry
        summary[c] = per_phase
    return summary


def summarize_devices(docs, margins=None):
    """Summarize the scorecards of one family on several devices.

    Parameters
    ----------
    docs : dict
        Device name -> scorecard document of :func:`evaluate_family` on that device.
    margins : dict, optional
        Device name -> ``{controller: StabilityMargins}`` of its feedback laws.

    Returns
    -------
    dict
        ``{'devices': [...], 'against_conventional': {controller: {phase: {kind:
        {...}}}}, 'against_two_dof': {controller: {...}}, 'margins': {...}}``:
        over every device x member pair (phases of at least :data:`MIN_PHASE_S`),
        the wins, losses, median and worst ratio of each controller's RMS error to
        conventional's, and to 2 DOF's where 2 DOF ran.
    """
    def pairs(controller, reference, phase, kind):
        out = []
        for device, doc in docs.items():
            for m in doc['members']:
                mine = m['runs'].get(controller, {}).get('phases', {}).get(phase)
                base = m['runs'].get(reference, {}).get('phases', {}).get(phase)
                if mine is None or base is None:
                    continue
                if min(mine['duration_s'], base['duration_s']) < MIN_PHASE_S:
                    continue
                key = 'position_rms_m' if kind == 'position' else 'velocity_rms_m_s'
                ratio = _ratio(mine[key], base[key])
                if ratio is not None:
                    out.append((ratio, f"{device}/{m['name']}"))
        return out

    def table(reference):
        result = {}
        ran = [c for doc in docs.values() for c in doc['controllers']]
        if reference not in ran:
            return result
        for c in dict.fromkeys(c for c in ran if c not in (reference, 'conventional')):
            per_phase = {}
            for phase in SCORE_PHASES:
                entry = {}
                for kind in ('position', 'velocity'):
                    found = pairs(c, reference, phase, kind)
                    if not found:
                        continue
                    figures, worst = _ratio_statistics(found)
                    entry[kind] = {'pairs': len(found), **figures, 'worst': worst}
                if entry:
                    per_phase[phase] = entry
            if per_phase:
                result[c] = per_phase
        return result

    summary = {'devices': list(docs), 'against_conventional': table('conventional'),
               'against_two_dof': table('two_dof')}
    if margins:
        summary['margins'] = {
            device: {c: {'phase_margin_deg': m.phase_margin_deg,
                         'gain_margin_db': m.gain_margin_db,
                         'gain_crossover_rad_s': m.gain_crossover_rad_s}
                     for c, m in laws.items()}
            for device, laws in margins.items()}
    return summary


def devices_markdown(summary):
    """Return the device summary of :func:`summarize_devices` as Markdown."""
    out = io.StringIO()
    out.write(f"# Devices: {len(summary['devices'])} ({', '.join(summary['devices'])})\n\n")
    for title, key in (('against conventional', 'against_conventional'),
                       ('against 2 DOF', 'against_two_dof')):
        for c, phases in summary[key].items():
            out.write(f'## {c} {title} (RMS ratio over every device x member; below 1:'
                      f' {c} tracks closer)\n\n')
            out.write('| phase | pairs | x wins | x losses | x median | x worst |'
                      ' v wins | v losses | v median | v worst |\n')
            out.write('|---|---|---|---|---|---|---|---|---|---|\n')
            for phase, e in phases.items():
                cells = [phase, str((e.get('position') or e.get('velocity'))['pairs'])]
                for kind in ('position', 'velocity'):
                    x = e.get(kind)
                    cells += ([str(x['wins']), str(x['losses']), f"{x['median_ratio']:.3g}",
                               f"{x['worst_ratio']:.3g} ({x['worst']})"] if x
                              else ['', '', '', ''])
                out.write('| ' + ' | '.join(cells) + ' |\n')
            out.write('\n')
    if 'margins' in summary:
        laws = sorted({c for m in summary['margins'].values() for c in m})
        out.write('## Margins of the feedback laws on each device\n\n| device | '
                  + ' | '.join(f'{c} PM deg | {c} GM dB' for c in laws) + ' |\n')
        out.write('|---|' + '---|---|' * len(laws) + '\n')
        for device, m in summary['margins'].items():
            out.write(f'| {device} | ' + ' | '.join(
                f"{m[c]['phase_margin_deg']:.1f} | {m[c]['gain_margin_db']:.1f}" for c in laws)
                + ' |\n')
    return out.getvalue()


def _rows(doc):
    for m in doc['members']:
        for c, r in m['runs'].items():
            for phase in SCORE_PHASES:
                fig = r['phases'].get(phase)
                if fig is None:
                    continue
                yield {'member': m['name'], 'controller': c, 'phase': phase,
                       'duration_s': fig['duration_s'],
                       'position_rms_mm': fig['position_rms_m'] * 1e3,
                       'position_max_mm': fig['position_max_m'] * 1e3,
                       'velocity_rms_mm_s': fig['velocity_rms_m_s'] * 1e3,
                       'velocity_max_mm_s': fig['velocity_max_m_s'] * 1e3,
                       'position_rms_ratio': fig['position_rms_ratio'],
                       'velocity_rms_ratio': fig['velocity_rms_ratio'],
                       'blows': r['blows'], 'split_s': r['split_s']}


def _cell(v, fmt='.3f'):
    return '' if v is None else format(v, fmt)


def scorecard_markdown(doc):
    """Return the scorecard as Markdown: summary per phase, then every row."""
    out = io.StringIO()
    fam = doc.get('family', {})
    out.write(f"# Scorecard: {fam.get('name', '?')}\n\n")
    out.write(f"{len(doc['members'])} members x {len(doc['controllers'])} controllers"
              f" ({', '.join(doc['controllers'])}), chiseling axis; {doc['runs']} runs in"
              f" {doc['wall_s']:.1f} s with {doc['jobs']} worker(s).\n\n")
    failed = doc.get('failed') or []
    if failed:
        out.write(f"**{len(failed)} of {doc['runs']} runs failed**; their members are left"
                  ' out of the tables:\n\n| member | controller | error |\n|---|---|---|\n')
        for f in failed:
            error = f['error'].replace('|', '\\|')
            out.write(f"| {f['member']} | {f['controller']} | {error} |\n")
        out.write('\n')
    for c, phases in doc['summary'].items():
        out.write(f'## {c} against conventional (RMS ratio; below 1: {c} tracks closer)\n\n')
        out.write(f'Phases shorter than {MIN_PHASE_S:g} s (e.g. a chiseling phase that is'
                  ' one blow because the tissue split on it) are left out: column short.\n\n')
        out.write('| phase | members | short | position wins | losses | median | worst (member) |'
                  ' velocity wins | losses | median | worst (member) |\n')
        out.write('|---|---|---|---|---|---|---|---|---|---|---|\n')
        for phase, e in phases.items():
            p, v = e.get('position'), e.get('velocity')
            first = p or v
            cells = [phase, str(first['members']), str(first['short'])]
            for x in (p, v):
                cells += ([str(x['wins']), str(x['losses']), f"{x['median_ratio']:.3f}",
                           f"{x['worst_ratio']:.3f} ({x['worst_member']})"] if x
                          else ['', '', '', ''])
            out.write('| ' + ' | '.join(cells) + ' |\n')
        out.write('\n')
    out.write('## Every member\n\n| member | controller | phase | s | x rms mm | x max mm |'
              ' v rms mm/s | v max mm/s | x ratio | v ratio | blows | split s |\n')
    out.write('|' + '---|' * 12 + '\n')
    for r in _rows(doc):
        out.write(f"| {r['member']} | {r['controller']} | {r['phase']} | {r['duration_s']:.3f}"
                  f" | {r['position_rms_mm']:.3f} | {r['position_max_mm']:.3f}"
                  f" | {r['velocity_rms_mm_s']:.2f} | {r['velocity_max_mm_s']:.2f}"
                  f" | {_cell(r['position_rms_ratio'])} | {_cell(r['velocity_rms_ratio'])}"
                  f" | {r['blows']} | {_cell(r['split_s'])} |\n")
    return out.getvalue()


def write_scorecard(doc, out_dir, members=None):
    """Write scorecard.json, .csv, .md (and members/*.yaml); return the paths written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {'json': out_dir / 'scorecard.json', 'csv': out_dir / 'scorecard.csv',
             'md': out_dir / 'scorecard.md'}
    paths['json'].write_text(json.dumps(doc, indent=1) + '\n', encoding='utf-8')
    with open(paths['csv'], 'w', newline='', encoding='utf-8') as f:
        writer = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        writer.writeheader()
        for row in _rows(doc):
            writer.writerow({k: ('' if v is None else v) for k, v in row.items()})
    paths['md'].write_text(scorecard_markdown(doc), encoding='utf-8')
    if members:
        (out_dir / 'members').mkdir(exist_ok=True)
        for name, _, document in members:
            (out_dir / 'members' / f'{name}.yaml').write_text(
                yaml.safe_dump(document, sort_keys=False), encoding='utf-8')
    return paths


def progress_line(stream=None):
    """Return a ``progress`` callback printing one updating line to ``stream`` (stderr)."""
    def show(done, total, result, elapsed):
        out = stream or sys.stderr
        end = '\n' if done == total else ''
        out.write(f"\rchisel evaluate: {done}/{total} runs ({result['member']}"
                  f" {result['controller']}) {elapsed:.1f} s{end}")
        out.flush()
    return show
