"""`chisel graph` and `chisel bench` as a user types them (real processes, real DDS)."""

import json
import subprocess
import sys

from conftest import CONFIG, SCENARIO, WORKSPACE


def _chisel(*args, timeout=300):
    return subprocess.run([sys.executable, '-m', 'chisel_cli.cli', *args], cwd=WORKSPACE,
                          capture_output=True, text=True, timeout=timeout)


def test_graph_prints_events_errors_and_timing(tmp_path):
    result = _chisel('graph', '--config', str(CONFIG), '--scenario', str(SCENARIO),
                     '--mode', 'lockstep', '--duration', '2.0', '--out', str(tmp_path / 'g'))
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert 'controller: two_dof' in out and 'cycles: 2000' in out
    assert 'timing (lockstep)' in out and 'lost samples 0' in out
    assert (tmp_path / 'g' / 'bag' / 'metadata.yaml').is_file()


def test_graph_refuses_a_missing_scenario(tmp_path):
    result = _chisel('graph', '--scenario', str(tmp_path / 'nope.yaml'), '--out',
                     str(tmp_path / 'g'))
    assert result.returncode == 2
    assert result.stderr.strip().count('\n') == 0 and 'nope.yaml' in result.stderr


def test_bench_reports_realtime_beside_its_floor(tmp_path):
    result = _chisel('bench', '--config', str(CONFIG), '--scenario', str(SCENARIO),
                     '--duration', '2.0', '--repeat', '1', '--json', '--out', str(tmp_path / 'b'))
    assert result.returncode == 0, result.stderr
    figures = json.loads(result.stdout)
    rt, floor, lk = figures['realtime'], figures['floor'], figures['lockstep']
    # The floor carries the realtime figures' keys (the outcome is the graph's own).
    assert set(floor) == set(rt) - {'outcome', 'control_period_s'}
    assert rt['sensor_samples'] >= 1500 and floor['sensor_samples'] >= 1500
    for run in (rt, floor):
        assert run['latency_p50_ms'] <= run['latency_p99_ms'] <= run['latency_max_ms']
        assert run['cpu_cores'] > 0
    assert set(rt['cpu_s_per_process']) == {'container'}
    assert lk['steps'] == 2000 and lk['steps_per_s'] > 0
    assert len(figures['runs']) == 1 and figures['settings']['shape'] == 'container'


def test_bench_processes_shape_reports_its_own_floor(tmp_path):
    result = _chisel('bench', '--config', str(CONFIG), '--scenario', str(SCENARIO),
                     '--duration', '2.0', '--repeat', '1', '--json', '--shape', 'processes',
                     '--out', str(tmp_path / 'b'))
    assert result.returncode == 0, result.stderr
    figures = json.loads(result.stdout)
    rt, floor = figures['realtime'], figures['floor']
    assert set(floor) == set(rt) - {'outcome', 'control_period_s'}
    # One floor process per node, named as the graph's processes (the floor records nothing).
    nodes = {'force_sensor', 'virtual_model', 'admittance', 'drive_sim'}
    assert set(floor['cpu_s_per_process']) == nodes
    assert set(rt['cpu_s_per_process']) == nodes | {'recorder'}
    assert floor['sensor_samples'] >= 1500 and floor['cpu_cores'] > 0
    assert floor['latency_p50_ms'] <= floor['latency_p99_ms'] <= floor['latency_max_ms']
    assert figures['settings']['shape'] == 'processes'


def test_bench_refuses_bad_options(tmp_path):
    result = _chisel('bench', '--repeat', '0', '--out', str(tmp_path / 'b'))
    assert result.returncode == 2 and result.stderr.strip() == \
        'chisel bench: error: --repeat: must be >= 1, got 0'
