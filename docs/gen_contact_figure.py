"""Draw docs/figures/contact_chatter.png and print the light-hold table of docs/results.md.

Run from the workspace root with the workspace sourced (about a minute):

    python docs/gen_contact_figure.py docs/figures/contact_chatter.png

and the hold in the realtime graph on the ball-screw device, RUNS runs of the
three controllers, each graph run's bags under OUT (about 30 s a run):

    python docs/gen_contact_figure.py --realtime RUNS OUT [CONFIG]

(CONFIG: another parameter file than config/chisel.yaml, e.g. one with another gain),

and the 2 DOF hold on the ball screw against the phase lead's gain ``k`` (Eq 18;
the paper's is 3 1/s), with the whole scenario's split and run RMS on both devices
(about 10 s a gain):

    python docs/gen_contact_figure.py --two-dof-gains 3 4 5 6

The default scenario's 0.2 N hold (docs/design.md, *Contact without chatter*),
simulated in-process with the printed Eq 14 (``situation.exit_lookahead_s: 0``),
with the lookahead alone, with the lookahead and the reference's own contact
(``situation.model_contact``) and with the default rule (both, and conventional
control's model entering where the drive rests, ``situation.entry_sync``), without
and with a loop
delay (the drive's own ``delay.measurement_s`` and ``delay.command_s``, as the
closed-loop tests set them). A documentation generator like ``gen_parameters.py``, not part of a
package: it draws with matplotlib and saves as `chisel_analysis.plot` does.
"""

from pathlib import Path
import sys

from matplotlib.figure import Figure
import numpy as np

from chisel_analysis.config import load_config
from chisel_analysis.plot import save_figure
from chisel_analysis.simulator import Simulation
from chisel_force_sensor.scenario import Scenario

WORKSPACE = Path(__file__).resolve().parents[1]

CONFIG = WORKSPACE / 'config' / 'chisel.yaml'
SCENARIO = WORKSPACE / 'config' / 'scenarios' / 'default.yaml'
BALLSCREW = WORKSPACE / 'config' / 'devices' / 'ballscrew.yaml'
DT = 0.001
HOLD = (4.3, 4.6)      # [s] the 0.2 N hold from 100 ms after it began to the first blow
WINDOW = (4.40, 4.56)  # [s] the time series drawn
DELAYS = {0: (0, 0), 1: (1, 0), 2: (1, 1), 3: (2, 1)}  # total [ms]: (measurement, command)
CONTROLLERS = ('conventional', 'two_dof', 'model_following')
Y = 1


def simulate(controller, rule, delay_ms, wrench, axes=3, device=None, gain=None):
    """Return ``(run, true drive positions)`` of the scenario up to the first blow.

    ``rule`` is ``(exit lookahead [s], the reference's own contact, the entry
    re-sync)``; with a ``device`` file its own delays apply and ``delay_ms`` must be 0;
    ``gain`` replaces the phase lead's ``k`` (Eq 18).
    """
    measurement, command = DELAYS[delay_ms]
    lookahead_s, model_contact, entry_sync = rule
    overrides = {'admittance': {'controller': controller},
                 'virtual_model': {'situation.exit_lookahead_s': lookahead_s,
                                   'situation.model_contact': model_contact,
                                   'situation.entry_sync': entry_sync},
                 'drive_sim': {'delay.measurement_s': measurement * DT,
                               'delay.command_s': command * DT}}
    if device is not None:
        del overrides['drive_sim']
    if gain is not None:
        overrides['admittance']['phase_lead.gain_per_s'] = gain
    sim = Simulation(load_config(CONFIG, overrides, axes=axes, device=device))
    positions = [sim.drive.true_position.copy()]   # at t_0, then after each step
    run = sim.run(wrench[:int(round(HOLD[1] / DT))], on_cycle=lambda t_ns, messages:
                  positions.append(sim.drive.true_position.copy()))
    return run, np.array(positions[:-1])


def hold_peak_to_peak_um(run, positions):
    """Peak-to-peak drive motion on the chiseling axis during the hold [um]."""
    t = run.time_s
    y = positions[(t >= HOLD[0]) & (t < HOLD[1]), Y]
    return 1e6 * (y.max() - y.min())


def _series(ax, run, positions, title, dashed=None):
    t = run.time_s
    m = (t >= WINDOW[0]) & (t < WINDOW[1])
    ms = 1e3 * (t[m] - WINDOW[0])
    air = ~run.contact[m]
    ax.fill_between(ms, 0, 1, where=air, step='post', color='0.85',
                    transform=ax.get_xaxis_transform(), label='situation (b), air')
    ax.plot(ms, 1e6 * positions[m, Y], color='C0', label='drive $x_d$')
    ax.plot(ms, 1e6 * run.reference_position_m[m, Y], color='C1', label='reference $x_{ref}$')
    if dashed is not None:
        ax.plot(ms, 1e6 * dashed[m, Y], color='C0', ls='--', lw=1.0,
                label='drive, 3 ms loop delay')
    ax.axhline(0.0, color='k', lw=0.8)
    ax.set_ylabel('position on y [µm] (z = 0)')
    ax.set_xlabel(f'time from {WINDOW[0]:.2f} s [ms]')
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, loc='upper right')


def main(path):
    """Draw the figure at ``path``; print the hold table (Markdown)."""
    wrench = Scenario.from_yaml(SCENARIO).samples(DT)
    default = load_config(CONFIG)['virtual_model']['situation.exit_lookahead_s']
    printed, lookahead = (0.0, False, False), (default, False, False)
    own, synced = (default, True, False), (default, True, True)
    rules = {printed: 'printed', lookahead: f'tau = {1e3 * default:g} ms',
             own: f'tau = {1e3 * default:g} ms + reference own contact',
             synced: f'tau = {1e3 * default:g} ms + reference own contact + entry sync'}
    table = {}
    for controller in CONTROLLERS:
        for rule in rules:
            for delay in DELAYS:
                run, y = simulate(controller, rule, delay, wrench)
                table[controller, rule, delay] = hold_peak_to_peak_um(run, y)
    before, y_before = simulate('two_dof', printed, 0, wrench)
    after, y_after = simulate('two_dof', synced, 0, wrench)
    before3, y_before3 = simulate('two_dof', printed, 3, wrench)
    after3, y_after3 = simulate('two_dof', synced, 3, wrench)

    fig = Figure(figsize=(16, 10), dpi=100)
    axes = fig.subplots(2, 2)
    _series(axes[0, 0], before, y_before,
            '(a) 2 DOF, printed Eq 14 on $x_d$: the drive bounces about the surface',
            dashed=y_before3)
    t = before.time_s
    m = (t >= WINDOW[0]) & (t < WINDOW[1])
    ms = 1e3 * (t[m] - WINDOW[0])
    ax = axes[1, 0]
    ax.fill_between(ms, 0, 1, where=~before.contact[m], step='post', color='0.85',
                    transform=ax.get_xaxis_transform(), label='situation (b), air')
    v_ff = before.feedforward_velocity_m_s[m, Y]
    ax.plot(ms, 1e3 * v_ff, color='C2', label=r'feed-forward $v[\tilde P_V(F_v)]$')
    ax.plot(ms, 1e3 * (before.command_m_s[m, Y] - v_ff), color='C3',
            label='feedback $C(x_{ref} - x_d)$')
    ax.plot(ms, 1e3 * before.command_m_s[m, Y], color='k', lw=1.0, label='command $u$')
    ax.set_ylabel('velocity on y [mm/s]')
    ax.set_xlabel(f'time from {WINDOW[0]:.2f} s [ms]')
    ax.set_title('(b) the relay of (a): out of the tissue the feed-forward model is in air'
                 ' and accelerates, the lead pulls out', fontsize=10)
    ax.legend(fontsize=8, loc='upper right')
    _series(axes[0, 1], after, y_after,
            f'(c) 2 DOF, exit judged at $x_d + \\tau v_d$, $\\tau$ = {1e3 * default:g} ms,'
            ' the reference also by $x_{ref}$',
            dashed=y_after3)
    ax = axes[1, 1]
    delays = list(DELAYS)
    for i, controller in enumerate(CONTROLLERS):
        for rule, style in zip(rules, (':', '--', '-.', '-')):
            ax.plot(delays, [table[controller, rule, d] for d in delays], style,
                    marker='o', color=f'C{i}', label=f'{controller}, {rules[rule]}')
    ax.axhline(5.0, color='k', lw=0.8, ls='--')
    ax.set_yscale('log')
    ax.set_xticks(delays)
    ax.set_xlabel('emulated total loop delay [ms]')
    ax.set_ylabel(f'peak-to-peak drive motion {HOLD[0]}–{HOLD[1]} s [µm]')
    ax.set_title('(d) the light hold, three axes (five give the same)', fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)

    print('| controller | Eq 14 | 0 ms | 1 ms | 2 ms | 3 ms |')
    print('|---|---|---|---|---|---|')
    for controller in CONTROLLERS:
        for rule in rules:
            cells = ' | '.join(f'{table[controller, rule, d]:.2f}' for d in delays)
            print(f'| {controller} | {rules[rule]} | {cells} |')
    for name, run, y in (('printed', before, y_before), ('default rule', after, y_after),
                         ('printed 3 ms', before3, y_before3),
                         ('default rule 3 ms', after3, y_after3)):
        hold = (run.time_s >= HOLD[0]) & (run.time_s < HOLD[1])
        switches = int(np.abs(np.diff(run.contact[hold].astype(int))).sum())
        print(f'2 DOF {name}: drive {1e6 * y[hold, Y].min():.2f} … {1e6 * y[hold, Y].max():.2f}'
              f' um, reference {1e6 * run.reference_position_m[hold, Y].min():.2f} …'
              f' {1e6 * run.reference_position_m[hold, Y].max():.2f} um, in contact'
              f' {100 * run.contact[hold].mean():.0f} %, {switches} switches in'
              f' {HOLD[1] - HOLD[0]:.1f} s')
    print(f'On {BALLSCREW.relative_to(WORKSPACE)}, peak-to-peak [um] (min … max) with'
          ' the lookahead alone, + reference own contact, + entry sync (the default):')
    for controller in CONTROLLERS:
        cells = []
        for rule in (lookahead, own, synced):
            run, y = simulate(controller, rule, 0, wrench, device=BALLSCREW)
            hold = (run.time_s >= HOLD[0]) & (run.time_s < HOLD[1])
            cells.append(f'{hold_peak_to_peak_um(run, y):.2f} ({1e6 * y[hold, Y].min():.1f}'
                         f' … {1e6 * y[hold, Y].max():.1f})')
        print(f'  {controller}: {", ".join(cells)}')


def realtime_holds(runs, out_dir, device=BALLSCREW, config=CONFIG):
    """Print the hold's peak-to-peak motion of ``runs`` realtime graph runs per controller.

    Each run is ``chisel graph --mode realtime --controller all --duration 4.7``
    on ``device``; the window is the simulator's (the bag's time from its first
    sample, the sensor's scenario time), the position the drive's measured one
    (``/chisel/joint_states``, encoder-quantized on a device with an encoder).
    """
    import subprocess

    from chisel_analysis.run_data import read_run

    results = {c: [] for c in CONTROLLERS}
    for i in range(runs):
        run_dir = Path(out_dir) / f'run{i}'
        subprocess.run(['chisel', 'graph', '--mode', 'realtime', '--controller', 'all',
                        '--config', str(config), '--device', str(device),
                        '--scenario', str(SCENARIO), '--duration', '4.7',
                        '--out', str(run_dir)], check=True, stdout=subprocess.DEVNULL)
        for controller in CONTROLLERS:
            run = read_run(run_dir / controller / 'bag')
            t = run.time_s
            hold = (t >= HOLD[0]) & (t < HOLD[1])
            y = run.drive_position_m[hold, Y]
            results[controller].append((1e6 * (y.max() - y.min()), 1e6 * y.min(),
                                        1e6 * y.max(), 100 * run.contact[hold].mean()))
    print(f'Realtime, {device.name}, {runs} run(s), peak-to-peak {HOLD[0]}–{HOLD[1]} s [um]'
          ' (min … max, in contact):')
    for controller, rows in results.items():
        cells = ', '.join(f'{p:.2f} ({lo:.1f} … {hi:.1f}, {c:.0f} %)' for p, lo, hi, c in rows)
        print(f'  {controller}: {cells}')


def two_dof_gains(gains):
    """Print, per phase lead gain ``k``: the 2 DOF hold on the ball screw, the split, the run RMS.

    The whole default scenario on the ideal device and on ``ballscrew.yaml``
    (the default rule); the RMS ratio is 2 DOF's position error over the run
    against conventional control's (whose command has no ``k``) on the same device.
    """
    from chisel_analysis.design import device_margins

    wrench = Scenario.from_yaml(SCENARIO).samples(DT)
    devices = {'ideal': None, BALLSCREW.stem: BALLSCREW}

    def whole_run(controller, k, device):
        overrides = {'admittance': {'controller': controller, 'phase_lead.gain_per_s': k}}
        config = load_config(CONFIG, overrides, axes=3, device=device)
        sim = Simulation(config)
        positions = [sim.drive.true_position.copy()]
        run = sim.run(wrench, on_cycle=lambda t_ns, messages:
                      positions.append(sim.drive.true_position.copy()))
        error = run.reference_position_m[:, Y] - run.drive_position_m[:, Y]
        return (run, np.array(positions[:-1]), np.sqrt(np.mean(error ** 2)), config)

    conventional = {name: whole_run('conventional', 3.0, d)[2] for name, d in devices.items()}
    print('| k [1/s] | device | hold peak-to-peak [um] | split | run RMS x, 2 DOF / conv.'
          ' | phase margin, gain margin on the device |')
    print('|---|---|---|---|---|---|')
    for k in gains:
        for name, device in devices.items():
            run, positions, rms, config = whole_run('two_dof', k, device)
            m = device_margins(config, 'two_dof', 'y')
            print(f'| {k:g} | {name} | {hold_peak_to_peak_um(run, positions):.1f} |'
                  f' {"yes" if run.split.any() else "no"} | {rms / conventional[name]:.3f} |'
                  f' {m.phase_margin_deg:.1f} deg, {m.gain_margin_db:.1f} dB |')
    print('The ideal device with 0, 1, 2, 3 ms of loop delay, 2 DOF hold peak-to-peak [um]:')
    rule = (load_config(CONFIG)['virtual_model']['situation.exit_lookahead_s'], True, True)
    for k in gains:
        holds = [f'{hold_peak_to_peak_um(*simulate("two_dof", rule, d, wrench, gain=k)):.2f}'
                 for d in DELAYS]
        print(f'  k = {k:g}: {", ".join(holds)}')


if __name__ == '__main__':
    if len(sys.argv) > 1 and sys.argv[1] == '--realtime':
        realtime_holds(int(sys.argv[2]), sys.argv[3],
                       config=sys.argv[4] if len(sys.argv) > 4 else CONFIG)
    elif len(sys.argv) > 1 and sys.argv[1] == '--two-dof-gains':
        two_dof_gains([float(k) for k in sys.argv[2:]])
    else:
        main(sys.argv[1] if len(sys.argv) > 1 else 'docs/figures/contact_chatter.png')
