"""The committed sample bags (bags/, from `make bags`) open and tell the paper's story."""

from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from chisel_common import topics

BAGS = Path(__file__).resolve().parents[1] / 'bags'


@pytest.mark.parametrize('name', ['default_conventional', 'default_two_dof'])
def test_rosbags_decodes_every_message(name):
    store = get_typestore(Stores.ROS2_JAZZY)
    counts = {}
    with AnyReader([BAGS / name], default_typestore=store) as reader:
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    for topic in topics.GRAPH_TOPICS:
        assert counts[topic] >= 7500, (topic, counts)


def test_sample_bags_show_the_paper_result():
    from chisel_analysis.analysis import analyze
    from chisel_analysis.run_data import read_run
    conv = analyze(read_run(BAGS / 'default_conventional'))
    two = analyze(read_run(BAGS / 'default_two_dof'))
    assert (conv.controller, two.controller) == ('conventional', 'two_dof')
    for phase in ('run', 'movement', 'chiseling'):
        assert two.figures[phase].position_rms_m['y'] < conv.figures[phase].position_rms_m['y']
    for phase in ('run', 'movement'):
        assert two.figures[phase].velocity_rms_m_s['y'] < conv.figures[phase].velocity_rms_m_s['y']
    assert conv.events.split_s is not None and two.events.split_s is not None
    # `make bags` records the default graph: five axes, the wrist twist turning the chisel.
    run = read_run(BAGS / 'default_two_dof')
    assert run.axis_names == topics.AXES + topics.ROTATION_AXES
    assert 0.001 < abs(run.drive_position_m[:, 3:]).max() < 0.2


@pytest.mark.parametrize('name, controller', [('default_conventional', 'conventional'),
                                              ('default_two_dof', 'two_dof')])
def test_sample_bags_are_what_the_simulator_computes_now(name, controller):
    # `make bags` records the lock-step graph, which equals the simulator bit
    # for bit: a change that moves any signal must record the bags again (they
    # were stale from 96e1585 until e50adf6, and no test said so).
    import numpy as np

    from chisel_analysis.config import load_config
    from chisel_analysis.run_data import read_run
    from chisel_analysis.simulator import Simulation
    from chisel_force_sensor.scenario import Scenario
    root = BAGS.parent
    bag = read_run(BAGS / name)
    config = load_config(root / 'config' / 'chisel.yaml',
                         {'admittance': {'controller': controller}}, axes=bag.num_axes)
    wrench = Scenario.from_yaml(root / 'config' / 'scenarios' / 'default.yaml').samples(0.001)
    run = Simulation(config).run(wrench[:bag.num_samples])
    for key, expected in run.arrays().items():
        np.testing.assert_array_equal(bag.arrays()[key], expected, err_msg=key)
