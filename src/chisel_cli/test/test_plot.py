"""chisel plot / bode / sweep: PNGs of the expected size that are not blank; one-line errors."""

import numpy as np
import pytest
from matplotlib.image import imread

from chisel_cli.cli import main
from chisel_analysis.config import load_config
from chisel_analysis.simulator import simulate_to_bag
from chisel_force_sensor.scenario import Scenario

from conftest import CONFIG

# A short story in 3 s: move in air, contact at the edge, two 100 N blows
# (Eq 15: 6.0 mm each, so the second splits the 10 mm tissue) with a 0.5 N
# hold that brings the chisel back onto the tissue between them, pull back.
SHORT = {'scenario': {
    'name': 'short', 'duration_s': 3.0,
    'noise': {'force_std_n': 0.05, 'seed': 3},
    'channels': {'fy': [
        {'type': 'ramp', 'start_s': 0.1, 'end_s': 0.2, 'from': 0.0, 'to': 1.0},
        {'type': 'constant', 'start_s': 0.2, 'end_s': 0.9, 'value': 1.0},
        {'type': 'constant', 'start_s': 0.9, 'end_s': 2.0, 'value': 0.5},
        {'type': 'blow', 'time_s': 1.0, 'peak': 100.0, 'width_s': 0.002},
        {'type': 'blow', 'time_s': 1.6, 'peak': 100.0, 'width_s': 0.002},
        {'type': 'ramp', 'start_s': 2.0, 'end_s': 2.6, 'from': -1.5, 'to': 0.0}]}}}


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    out = tmp_path_factory.mktemp('plot')
    scenario = Scenario.from_dict(SHORT)
    paths = {}
    for controller in ('conventional', 'two_dof'):
        config = load_config(CONFIG, {'admittance': {'controller': controller}})
        paths[controller] = out / controller
        run = simulate_to_bag(config, scenario.samples(config['drive_sim']['control_period_s']),
                              paths[controller], custom_data={'chisel.scenario': 'short'})
        assert run.split[-1], 'the short scenario must split the tissue'
    return paths


def assert_figure(path, width, height):
    assert path.is_file() and path.stat().st_size > 20_000
    image = imread(path)
    assert image.shape[:2] == (height, width)
    rgb = np.round(image[..., :3] * 255).astype(np.uint8).reshape(-1, 3)
    colours, counts = np.unique(rgb, axis=0, return_counts=True)
    # Several colours each covering a visible area (lines, shading, text), not one fill.
    assert np.count_nonzero(counts > 200) >= 8
    assert rgb.std() > 20.0
    return rgb


def test_plot_one_bag(bags, tmp_path, capsys):
    fig = tmp_path / 'one.png'
    assert main(['plot', str(bags['two_dof']), '-o', str(fig)]) == 0
    assert str(fig) in capsys.readouterr().out
    assert_figure(fig, 1600, 1400)


def test_plot_two_bags_overlaid(bags, tmp_path):
    fig = tmp_path / 'sub' / 'two.png'         # parent directories are created
    assert main(['plot', str(bags['conventional']), str(bags['two_dof']), '-o', str(fig)]) == 0
    rgb = assert_figure(fig, 1600, 1400)
    # Both run colours are drawn (Okabe-Ito vermillion and blue).
    for colour in ((0xD5, 0x5E, 0x00), (0x00, 0x72, 0xB2)):
        assert np.count_nonzero(np.all(np.abs(rgb.astype(int) - colour) < 12, axis=1)) > 500


def test_plot_another_axis(bags, tmp_path):
    fig = tmp_path / 'x.png'
    assert main(['plot', str(bags['two_dof']), '-o', str(fig), '--axis', 'x']) == 0
    assert_figure(fig, 1600, 1400)


def test_plot_errors_are_one_line(bags, tmp_path, capsys):
    assert main(['plot', str(tmp_path / 'nope'), '-o', str(tmp_path / 'f.png')]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count('\n') == 0 and 'nope' in err
    assert main(['plot', str(bags['two_dof']), '-o', str(tmp_path / 'f.jpg')]) == 2
    assert '.png' in capsys.readouterr().err
    assert main(['plot', str(bags['two_dof']), str(bags['two_dof']), str(bags['two_dof']),
                 '-o', str(tmp_path / 'f.png')]) == 2
    assert 'one or two bags' in capsys.readouterr().err


def test_bode_prints_margins_and_draws(tmp_path, capsys):
    fig = tmp_path / 'bode.png'
    assert main(['bode', '--config', str(CONFIG), '-o', str(fig)]) == 0
    out = capsys.readouterr().out
    assert 'gain crossover   4.0722 rad/s' in out and 'phase margin   97.34 deg' in out
    assert 'gain crossover   2.9997 rad/s' in out and 'phase margin   89.16 deg' in out
    for law in ('two_dof', 'model_following'):
        assert f'{law}: stable in all 27 cases' in out
    assert_figure(fig, 1600, 1000)


def test_bode_on_a_device_adds_its_delay_to_the_phase(capsys):
    device = CONFIG.parent / 'devices' / 'ballscrew.yaml'   # T_m, K_m as configured; 1.5 ms
    assert main(['bode', '--config', str(CONFIG), '--device', str(device)]) == 0
    lines = capsys.readouterr().out.splitlines()
    loops = [line for line in lines if 'gain crossover' in line]
    # One column for every loop's figures, whatever its label.
    assert len({line.index('gain crossover') for line in loops}) == 1, loops

    def figures(label):
        line, = [line for line in loops if line.startswith(label + ' ')]
        words = line[len(label):].split()
        return float(words[2]), float(words[6])   # crossover [rad/s], phase margin [deg]

    # A pure delay tau leaves the gain crossover where it is and takes w_c tau
    # off the phase margin: the device line against the nominal sampled loop.
    for law in ('two_dof', 'model_following'):
        (w_n, pm_n), (w_d, pm_d) = figures(f'{law} nominal'), figures(f'{law} on the device')
        assert w_d == pytest.approx(w_n, abs=1e-4)
        assert pm_n - pm_d == pytest.approx(np.degrees(w_n * 0.0015), abs=0.011)  # printed to 0.01


def test_sweep_table_check_and_figure(tmp_path, capsys):
    fig = tmp_path / 'sweep.png'
    assert main(['sweep', '--config', str(CONFIG), '--axes', '3', '--frequencies', '10', '20',
                 '30', '--settle-s', '1.0', '--check', '-o', str(fig)]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines()
            if line.startswith(('conventional', 'two_dof', 'model_following'))]
    assert len(rows) == 9 and all(line.endswith('yes') for line in rows)
    assert '9 of 9 points within 0.5 dB / 5 deg' in out
    assert_figure(fig, 1600, 1000)


def test_sweep_check_fails_when_the_analytic_model_is_wrong(monkeypatch, capsys):
    # Compare the simulated loop (T_m = 5 ms) with an analytic loop of a drive
    # ten times slower: --check must fail, so it is not a check that cannot fail.
    from chisel_analysis import design

    real = design.closed_loop_velocity

    def slow_drive(config, controller, axis=None):
        config = {node: dict(p) for node, p in config.items()}
        config['drive_sim']['time_constant_s'] = [0.05, 0.05, 0.05]
        return real(config, controller, axis)

    monkeypatch.setattr(design, 'closed_loop_velocity', slow_drive)
    rc = main(['sweep', '--config', str(CONFIG), '--controller', 'conventional',
               '--frequencies', '20', '--settle-s', '0.5', '--check'])
    captured = capsys.readouterr()
    assert rc == 1
    assert captured.out.splitlines()[1].endswith('NO')
    assert 'check failed: 1 point(s)' in captured.err


def test_bode_on_a_rotation_takes_the_rotational_numbers(capsys):
    assert main(['bode', '--config', str(CONFIG), '--axes', '5', '--axis', 'phi_y']) == 0
    out = capsys.readouterr().out
    # rotation.air.* and the rotational drive (T_m 5 ms, not y's 4.91 ms):
    # P_Dx C crosses at 4.0722 rad/s with 97.32 deg (y: 97.34 deg).
    assert 'axis phi_y (rotation): J = 0.05 kg m^2, c = 0.5 N m s/rad, T_m = 5 ms' in out
    assert 'phase margin   97.32 deg' in out and 'phase margin   97.34 deg' not in out
    for law in ('two_dof', 'model_following'):
        assert f'{law}: stable in all 27 cases' in out


def test_a_rotation_with_three_axes_is_a_one_line_error(capsys):
    for argv in (['bode', '--axes', '3', '--axis', 'phi_y'],
                 ['sweep', '--axes', '3', '--axis', 'phi_z', '--frequencies', '30']):
        assert main(argv[:1] + ['--config', str(CONFIG)] + argv[1:]) == 2
        captured = capsys.readouterr()
        assert captured.out == ''
        assert captured.err.count('\n') == 1 and 'needs axes: 5' in captured.err


def test_five_axis_sweep_check_covers_the_rotations(tmp_path, capsys):
    fig = tmp_path / 'sweep.png'
    assert main(['sweep', '--config', str(CONFIG), '--axes', '5', '--frequencies', '10', '20',
                 '30', '--settle-s', '1.0', '--check', '-o', str(fig)]) == 0
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines()
            if line.startswith(('conventional', 'two_dof', 'model_following'))]
    assert len(rows) == 18 and all(r[-1] == 'yes' for r in rows)
    for controller in ('conventional', 'two_dof', 'model_following'):
        axes = [r[2] for r in rows if r[0] == controller]
        assert axes == ['x', 'y', 'z', 'phi_y', 'phi_z', 'phi_y']
    assert '18 of 18 points within 0.5 dB / 5 deg' in out
    assert_figure(fig, 1600, 1000)
    assert_figure(tmp_path / 'sweep_rotation.png', 1600, 1000)


def test_sweep_on_one_rotation(capsys):
    assert main(['sweep', '--config', str(CONFIG), '--axes', '5', '--axis', 'phi_z',
                 '--controller', 'model_following', '--frequencies', '20', '30',
                 '--settle-s', '1.0', '--check']) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()
            if line.startswith('model_following')]
    assert [(r[1], r[2], r[-1]) for r in rows] == [
        ('20', 'phi_z', 'yes'), ('30', 'phi_z', 'yes')]


def test_sweep_rejects_bad_frequencies(capsys):
    assert main(['sweep', '--config', str(CONFIG), '--frequencies', '-1']) == 2
    assert '--frequencies' in capsys.readouterr().err
    assert main(['sweep', '--config', str(CONFIG), '--frequencies', '5000']) == 2
    assert 'Nyquist' in capsys.readouterr().err


def test_plot_a_rotation_of_a_five_axis_bag(bags, tmp_path):
    fig = tmp_path / 'phi_y.png'
    assert main(['plot', str(bags['two_dof']), '-o', str(fig), '--axis', 'phi_y']) == 0
    assert_figure(fig, 1600, 1400)


def test_a_rotation_of_a_three_axis_bag_is_a_one_line_error(tmp_path, capsys):
    config = load_config(CONFIG, axes=3)
    scenario = Scenario.from_dict(SHORT)
    simulate_to_bag(config, scenario.samples(0.001)[:500], tmp_path / 'three')
    assert main(['plot', str(tmp_path / 'three'), '-o', str(tmp_path / 'f.png'),
                 '--axis', 'phi_y']) == 2
    err = capsys.readouterr().err.strip()
    assert err.count('\n') == 0 and 'phi_y' in err and 'x, y, z' in err
