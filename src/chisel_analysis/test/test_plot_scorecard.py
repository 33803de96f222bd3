"""The scorecard heat map: small families labelled cell by cell, large ones bounded."""

import struct

import numpy as np
import pytest

from chisel_analysis.evaluate import SCORE_PHASES
from chisel_analysis.plot_scorecard import LABELLED_MEMBERS, plot_scorecard

DPI = 110  # plot_scorecard's


def _doc(n):
    rng = np.random.default_rng(3)
    phases = {p: {'duration_s': 1.0} for p in SCORE_PHASES}

    def run(scale):
        return {'phases': {p: dict(f, position_rms_m=scale * rng.uniform(1e-4, 1e-3),
                                   velocity_rms_m_s=scale * rng.uniform(1e-3, 1e-2),
                                   position_rms_ratio=scale, velocity_rms_ratio=scale)
                           for p, f in phases.items()}}
    members = [{'name': f'm_{i:04d}', 'runs': {'conventional': run(1.0),
                                               'two_dof': run(0.5)}} for i in range(n)]
    return {'controllers': ['conventional', 'two_dof'], 'members': members}


def _png_size(path):
    header = path.read_bytes()[:24]
    assert header[:8] == b'\x89PNG\r\n\x1a\n'
    return struct.unpack('>II', header[16:24])


@pytest.mark.parametrize('members', [3, LABELLED_MEMBERS, 1000])
def test_the_heat_map_height_stops_growing_past_the_labelled_size(members, tmp_path):
    width, height = _png_size(plot_scorecard(_doc(members), tmp_path / 'm.png'))
    bound = (1.2 + 0.32 * LABELLED_MEMBERS) * DPI   # one row of panels: one controller
    assert height <= bound * 1.05 and width <= 12 * DPI * 1.05
    if members <= LABELLED_MEMBERS:
        assert height >= (1.2 + 0.32 * members) * DPI * 0.8
