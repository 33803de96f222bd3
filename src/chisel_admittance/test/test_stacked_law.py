"""Laws for groups of axes side by side: the same as each law alone, switched together."""

import math

import numpy as np
import pytest

from chisel_admittance.admittance_law import AdmittanceLaw
from chisel_admittance.drive_inverse import DriveInverse
from chisel_admittance.phase_lead import PhaseLead
from chisel_admittance.stacked_law import StackedLaw

DT = 0.001


def _law(n, gain, limit, t_m):
    return AdmittanceLaw(PhaseLead(gain, 1.46, 0.42, DT, n), 'two_dof', limit, 0.05,
                         model_following=(PhaseLead(10 * gain, 1.46, 0.42, DT, n),
                                          DriveInverse([t_m] * n, [1.0] * n, DT, n)))


def _pair():
    return _law(3, 3.0, 0.76, 0.005), _law(2, 5.0, 20.61, 0.004)


def _inputs(rng):
    # x_ref, x_d, v_ff, v_ff_proper, v_ref, v_ref at t_k+1.
    return [rng.normal(0.0, 0.01, 5) for _ in range(6)]


def test_each_group_computes_what_its_law_alone_computes():
    trans, rot = _pair()
    stacked = StackedLaw(_pair())
    rng = np.random.default_rng(1)
    for k in range(300):
        if k == 100:
            trans.select('model_following')
            rot.select('model_following')
            stacked.select('model_following')
        ins = _inputs(rng)
        a = trans.step(*(v[:3] for v in ins))
        b = rot.step(*(v[3:] for v in ins))
        c = stacked.step(*ins)
        assert np.array_equal(c.velocity_m_s, np.concatenate([a.velocity_m_s, b.velocity_m_s]))
        assert np.array_equal(c.feedback_m_s, np.concatenate([a.feedback_m_s, b.feedback_m_s]))
    assert stacked.weights == trans.weights == rot.weights
    assert stacked.controller == 'model_following' and stacked.num_axes == 5


def test_each_group_keeps_its_own_velocity_limit():
    stacked = StackedLaw(_pair())
    big = [5.0] * 5
    cmd = stacked.step([0.0] * 5, [0.0] * 5, big, big, big, big)
    assert cmd.velocity_m_s.tolist() == [0.76] * 3 + [5.0] * 2
    cmd = stacked.step([0.0] * 5, [0.0] * 5, [50.0] * 5, [50.0] * 5, [50.0] * 5, [50.0] * 5)
    assert cmd.velocity_m_s.tolist() == [0.76] * 3 + [20.61] * 2


def test_a_non_finite_input_in_one_group_stops_all_and_advances_none():
    stacked, fresh = StackedLaw(_pair()), StackedLaw(_pair())
    rng = np.random.default_rng(2)
    ins = _inputs(rng)
    for i in (0, 5):  # the reference position, the reference's next velocity
        bad = [v.copy() for v in ins]
        bad[i][4] = math.nan
        cmd = stacked.step(*bad)
        assert cmd.rejected and not cmd.velocity_m_s.any()
    # No group advanced: the next good cycle equals a fresh law's first.
    assert np.array_equal(stacked.step(*ins).velocity_m_s, fresh.step(*ins).velocity_m_s)


def test_a_law_one_group_lacks_cannot_be_selected():
    trans = _law(3, 3.0, 0.76, 0.005)
    paper_only = AdmittanceLaw(PhaseLead(3.0, 1.46, 0.42, DT, 2), 'two_dof', 20.61)
    stacked = StackedLaw((trans, paper_only))
    assert stacked.available == ('two_dof', 'conventional')
    with pytest.raises(ValueError, match='controller must be one of two_dof, conventional'):
        stacked.select('model_following')
    assert trans.controller == 'two_dof'
