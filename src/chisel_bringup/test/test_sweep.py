"""Acceptance figures (docs/design.md): the loop in air matches s G_conv, s G_2dof, s G_mf."""

import numpy as np
import pytest

from chisel_bringup.config import load_config
from chisel_bringup.sweep import analytic_velocity_response, measure_velocity_response

from conftest import CONFIG


@pytest.fixture(scope='module')
def config():
    return load_config(CONFIG)


@pytest.mark.parametrize('controller', ['conventional', 'two_dof', 'model_following'])
def test_closed_loop_velocity_response_matches_analytic(config, controller):
    freqs = np.array([0.1, 0.3, 1.0, 3.0, 10.0, 30.0])
    measured = measure_velocity_response(config, controller, freqs)
    for j, w in enumerate(freqs):
        expected = analytic_velocity_response(config, controller, [w], measured.axes[j])[0]
        gain_db = 20 * np.log10(abs(measured.response[j]) / abs(expected))
        phase = np.degrees(np.angle(measured.response[j] / expected))
        assert abs(gain_db) < 0.5, (w, gain_db)
        assert abs(phase) < 5.0, (w, phase)


def test_the_two_controllers_differ_measurably(config):
    # Guard against a check that cannot fail: at 10 rad/s the analytic curves
    # differ by far more than the tolerance, and the measurement tells them apart.
    w = [10.0]
    conv = analytic_velocity_response(config, 'conventional', w)[0]
    two = analytic_velocity_response(config, 'two_dof', w)[0]
    assert abs(20 * np.log10(abs(two) / abs(conv))) > 1.0
    measured = measure_velocity_response(config, 'conventional', w).response[0]
    assert abs(np.degrees(np.angle(measured / two))) > 5.0 \
        or abs(20 * np.log10(abs(measured) / abs(two))) > 0.5


def test_model_following_lags_its_analytic_loop_only_by_the_held_force_sample(config):
    # The leading drive inverse makes P_Dv D^-1 = 1 at the sample instants: what is
    # left between the 1 kHz loop and s G_mf is the force sample held over a period,
    # a delay of dt/2 (phase -w dt/2, gain 1). The lagging inverse added a period more.
    dt = config['drive_sim']['control_period_s']
    freqs = np.array([10.0, 30.0])
    measured = measure_velocity_response(config, 'model_following', freqs)
    for j, w in enumerate(freqs):
        expected = analytic_velocity_response(config, 'model_following', [w],
                                              measured.axes[j])[0]
        ratio = measured.response[j] / expected
        assert abs(20 * np.log10(abs(ratio))) < 0.01, w
        assert np.degrees(np.angle(ratio)) == pytest.approx(-np.degrees(w * dt / 2), abs=0.1)
