"""Contact without chatter: the light hold of the default scenario, closed loop.

docs/design.md, *Contact without chatter*: judged on the drive's x_d alone
(the printed Eq 14, ``situation.exit_lookahead_s: 0``) the 2 DOF drive bounces
about the tissue surface while the operator holds the chisel on it with 0.2 N;
with the default lookahead and the reference's own contact
(``situation.model_contact``) it rests, under every controller, with up to
3 ms of loop delay. The hold is judged from 100 ms after the 0.2 N hold begins (4.2 s)
to the first blow (4.6 s), on the drive's own position (not the delayed
measurement the loop sees). The loop delay is the drive's own
(``delay.measurement_s``, ``delay.command_s``: docs/design.md, *The device model*).
"""

import numpy as np
import pytest

from chisel_analysis.analysis import analyze
from chisel_analysis.config import load_config
from chisel_analysis.simulator import Simulation
from chisel_force_sensor.scenario import Scenario

from conftest import CONFIG, SCENARIO

BALLSCREW = CONFIG.parents[0] / 'devices' / 'ballscrew.yaml'
DT = 0.001
HOLD = (4.3, 4.6)      # [s]: the 0.2 N hold, 100 ms after it began, up to the first blow
Y = 1
CONTROLLERS = ('conventional', 'two_dof', 'model_following')


@pytest.fixture(scope='module')
def wrench():
    return Scenario.from_yaml(SCENARIO).samples(DT)


def _run(wrench, controller, *, axes=3, delay=(0, 0), lookahead_s=None, model_contact=None,
         until_s=None, device=None, entry_sync=None):
    """Simulate; return the analysed run and the drive's own positions [m].

    ``delay`` is ``(measurement, command)`` in periods; a ``device`` file brings its own.
    """
    overrides = {'admittance': {'controller': controller},
                 'drive_sim': {'delay.measurement_s': delay[0] * DT,
                               'delay.command_s': delay[1] * DT}}
    if device is not None:
        del overrides['drive_sim']
    if entry_sync is not None:
        overrides['virtual_model'] = {'situation.entry_sync': entry_sync}
    if lookahead_s is not None:   # the printed Eq 14 (0) or another lookahead, Eq 14 alone
        overrides.setdefault('virtual_model', {}).update({
            'situation.exit_lookahead_s': lookahead_s, 'situation.model_contact': False})
    if model_contact is not None:
        overrides.setdefault('virtual_model', {})['situation.model_contact'] = model_contact
    sim = Simulation(load_config(CONFIG, overrides, axes=axes, device=device))
    positions = [sim.drive.true_position.copy()]   # at t_0, then after each step
    samples = wrench if until_s is None else wrench[:int(round(until_s / DT))]
    run = sim.run(samples, on_cycle=lambda t_ns, messages: positions.append(
        sim.drive.true_position.copy()))
    return run, np.array(positions[:-1])


def _hold_peak_to_peak_m(run, positions):
    t = run.time_s
    y = positions[(t >= HOLD[0]) & (t < HOLD[1]), Y]
    return y.max() - y.min()


@pytest.mark.parametrize('controller', CONTROLLERS)
@pytest.mark.parametrize('delay', [(0, 0), (1, 0), (1, 1), (2, 1)],
                         ids=['0ms', '1ms', '2ms', '3ms'])
def test_a_light_hold_rests_on_the_tissue(wrench, controller, delay):
    run, y = _run(wrench, controller, delay=delay, until_s=HOLD[1])
    t = run.time_s
    hold = (t >= HOLD[0]) & (t < HOLD[1])
    assert run.contact[hold].mean() > 0.5          # held on the tissue, not beside it
    assert _hold_peak_to_peak_m(run, y) < 5e-6


@pytest.mark.parametrize('axes', [3, 5])
def test_the_printed_eq14_chatters_and_the_lookahead_does_not(wrench, axes):
    # The mechanism the parameter exists for, with 3 ms of loop delay: the
    # printed rule bounces by tens of micrometres, the lookahead a fifth of it.
    delay = (2, 1)
    printed = _hold_peak_to_peak_m(*_run(wrench, 'two_dof', axes=axes, delay=delay,
                                         lookahead_s=0.0, until_s=HOLD[1]))
    default = _hold_peak_to_peak_m(*_run(wrench, 'two_dof', axes=axes, delay=delay,
                                         until_s=HOLD[1]))
    assert printed > 20e-6
    assert default < printed / 4


def test_without_delay_the_printed_eq14_bounces_about_the_surface(wrench):
    run, y = _run(wrench, 'two_dof', lookahead_s=0.0, until_s=HOLD[1])
    t = run.time_s
    hold = (t >= HOLD[0]) & (t < HOLD[1])
    assert y[hold, Y].min() < 0.0 < y[hold, Y].max()     # in and out of the tissue
    assert 0.1 < run.contact[hold].mean() < 0.9
    assert _hold_peak_to_peak_m(run, y) > 10e-6


@pytest.mark.parametrize('controller', ['conventional', 'two_dof'])
def test_the_tissue_still_splits_with_loop_delay(wrench, controller):
    events = analyze(_run(wrench, controller, delay=(1, 1))[0]).events
    assert [b['advance_m'] > 0.0 for b in events.blows] == [True, True, True]
    assert events.split_s is not None and events.split_s >= events.blows[2]['end_s']


def test_the_reference_own_contact_brings_the_3ms_hold_below_5um(wrench):
    # With Eq 14 on the drive alone the reference switches on with its spring
    # compressed; the 3 ms hold then moves 5.6 um (docs/results.md).
    def hold(model_contact):
        return _hold_peak_to_peak_m(*_run(wrench, 'two_dof', delay=(2, 1),
                                          model_contact=model_contact, until_s=HOLD[1]))

    assert hold(True) < 5e-6 < hold(False)


def test_the_held_reference_rests_at_the_static_compression_of_the_tissue(wrench):
    # Held with 0.2 N on the tissue, the reference (which now feels the tissue by
    # its own position) rests at z + F / k (Table 1's contact spring); judged on
    # the drive alone it sank micrometres deeper in every air episode.
    run, _ = _run(wrench, 'two_dof', until_s=HOLD[1])
    hold = (run.time_s >= HOLD[0]) & (run.time_s < HOLD[1])
    rest = 0.2 / load_config(CONFIG)['virtual_model']['contact.stiffness_n_m']
    assert np.max(np.abs(run.reference_position_m[hold, Y] - rest)) < 0.1 * rest


def test_conventional_control_relays_on_the_ball_screw_unless_its_model_enters_at_rest(wrench):
    # On the friction device conventional control's feed-forward model runs ahead
    # of the drive; switched to contact on the drive's position with its spring
    # already compressed, it throws the drive out, again and again (a relay of
    # hundreds of micrometres, the drive mostly in air). Entering where the drive
    # will rest, it holds (docs/design.md, *Contact without chatter*).
    def hold(entry_sync):
        run, y = _run(wrench, 'conventional', device=BALLSCREW, entry_sync=entry_sync,
                      until_s=HOLD[1])
        t = run.time_s
        return _hold_peak_to_peak_m(run, y), run.contact[(t >= HOLD[0]) & (t < HOLD[1])].mean()

    printed, synced = hold(False), hold(True)
    assert printed[0] > 100e-6 and printed[1] < 0.5
    assert synced[0] < 5e-6 and synced[1] == 1.0


def test_model_following_holds_still_on_the_ball_screw(wrench):
    # Its integral action takes the friction's offset out: the drive rests
    # micrometres from the surface, moving less than 5 um.
    assert _hold_peak_to_peak_m(*_run(wrench, 'model_following', device=BALLSCREW,
                                      until_s=HOLD[1])) < 5e-6


def test_conventional_control_splits_on_the_ball_screw(wrench):
    events = analyze(_run(wrench, 'conventional', device=BALLSCREW)[0]).events
    assert events.split_s is not None and events.split_s >= events.blows[2]['end_s']
