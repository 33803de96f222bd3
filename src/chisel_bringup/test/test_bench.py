"""Bench figures: medians over runs (the graph runs themselves are in test/)."""

from chisel_bringup.bench import format_bench, median_figures


def _run(p99, split, ratio):
    return {'realtime': {'latency_p99_ms': p99, 'control_period_s': 0.001,
                         'outcome': {'split_blow': split, 'phase_error_ratio': ratio}},
            'floor': {'latency_p99_ms': p99 / 2}, 'lockstep': {'steps_per_s': 2000 + p99}}


def test_medians_per_figure_with_missing_values():
    runs = [_run(1.0, 3, {'run': {'position_rms_ratio': 1.0}}),
            _run(3.0, None, {'run': {'position_rms_ratio': None}}),
            _run(2.0, 3, None)]
    m = median_figures(runs)
    assert m['realtime']['latency_p99_ms'] == 2.0
    assert m['floor']['latency_p99_ms'] == 1.0
    assert m['realtime']['outcome']['split_blow'] == 3
    assert m['realtime']['outcome']['phase_error_ratio'] == {'run': {'position_rms_ratio': 1.0}}
    text = format_bench(dict(m, settings={'repeat': 3, 'duration_s': 10, 'shape': 'container'}))
    assert 'p99 [ms]' in text and ' 2.000 ' in text and ' 2.00' in text  # value and ratio


def test_compute_figures_are_medians_and_printed():
    runs = [dict(_run(1.0, 3, None),
                 compute_us_per_cycle={'axes': 5, 'compiled_median': c, 'compiled_p99': 2 * c,
                                       'python_median': 60.0, 'python_p99': 90.0,
                                       'ratio_median': 60.0 / c},
                 sim_realtime_factor={'axes': 5, 'compiled': 100.0 * c, 'python': 4.0,
                                      'ratio': 25.0 * c})
            for c in (1.0, 4.0, 2.0)]
    m = median_figures(runs)
    assert m['compute_us_per_cycle']['compiled_median'] == 2.0
    assert m['sim_realtime_factor']['compiled'] == 200.0
    text = format_bench(dict(m, settings={'repeat': 3, 'duration_s': 10, 'shape': 'container'}))
    assert 'compute per cycle (model + law + drive, 5 axes) [us]: compiled median 2.00' in text
    assert 'simulator realtime factor (5 axes): compiled 200.0, Python 4.0' in text


def test_without_compute_figures_the_table_has_no_compute_lines():
    text = format_bench(dict(median_figures([_run(1.0, 3, None)]), settings={}))
    assert 'compute per cycle' not in text


def test_live_lines_show_the_cpu_the_bridge_adds():
    run = _run(1.0, 3, None)
    run['live'] = {'cpu_cores': 0.5, 'bridge_cpu_cores_added': 0.125, 'latency_p99_ms': 0.4,
                   'latency_p99.9_ms': 0.9, 'stale_percent': 0.0, 'lost_samples': 0,
                   'late_tick_percent': 0.01, 'cpu_s_per_process': {'container': 5.0},
                   'client': {'channels': ['/a', '/b'], 'cpu_s': 1.5, 'received_percent': 99.5,
                              'topics': {'/a': {'rate_hz': 999.0}, '/b': {'rate_hz': 5.0}}}}
    text = format_bench(dict(median_figures([run]), settings={}))
    assert ('live view (foxglove_bridge + 1 client on 2 topics): CPU the bridge adds 0.125'
            ' cores (graph 0.500 with it; client\'s own 1.50 s)') in text
    assert 'client received 99.5 % of the wrenches, 5-999 messages/s per topic' in text
    assert 'live view' not in format_bench(dict(median_figures([_run(1.0, 3, None)]),
                                                settings={}))
