"""chisel_admittance.engage: the ramp a command fades in with after a break."""

import numpy as np
import pytest

from chisel_admittance.engage import EngageRamp


def test_weights_rise_linearly_to_one_over_the_ramp():
    ramp = EngageRamp(0.1, 0.001)
    weights = [ramp.step() for _ in range(120)]
    # 100 commands from 1/100 to 1, then 1.
    np.testing.assert_allclose(weights[:100], np.arange(1, 101) / 100.0, rtol=1e-12)
    assert weights[100:] == [1.0] * 20
    assert ramp.engaged


def test_a_constant_command_steps_by_at_most_u_dt_over_ramp():
    ramp = EngageRamp(0.1, 0.001)
    u = 0.76  # the velocity limit
    commands = [0.0] + [u * ramp.step() for _ in range(150)]
    assert max(np.diff(commands)) == pytest.approx(u * 0.001 / 0.1)


def test_disengage_starts_over_and_zero_ramp_engages_at_once():
    ramp = EngageRamp(0.05, 0.001, engaged=True)
    assert ramp.engaged and ramp.step() == 1.0
    ramp.disengage()
    assert not ramp.engaged and ramp.step() == pytest.approx(0.02)
    assert EngageRamp(0.0, 0.001).step() == 1.0


@pytest.mark.parametrize('kwargs, name', [({'ramp_s': -1.0, 'dt_s': 0.001}, 'ramp_s'),
                                          ({'ramp_s': 0.1, 'dt_s': 0.0}, 'dt_s')])
def test_bad_arguments_name_themselves(kwargs, name):
    with pytest.raises(ValueError, match=name):
        EngageRamp(**kwargs)
