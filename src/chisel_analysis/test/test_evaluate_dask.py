"""chisel_analysis.evaluate on Dask: the same figures as in process, faults reported.

A local cluster of three worker processes runs a tiny family (three members,
one blow, two controllers); the in-process ``jobs=1`` run of the same family is
the reference the Dask results must equal exactly (the simulation is
deterministic). A worker really dies (``os._exit``) in one test.
"""

import copy
import functools
import os
import socket
import time

import pytest
import yaml

from chisel_analysis.config import load_config
from chisel_analysis.evaluate import (batch_size, dask_client, evaluate_family, run_member,
                                      scorecard_markdown, SchedulerError)
from chisel_force_sensor.family import load_family

from conftest import CONFIG

TINY = {'family': {'name': 'tiny', 'sampler': {'type': 'grid'},
                   'parameters': {'contact_stiffness_n_m': [3.0e4, 1.0e5, 3.0e5],
                                  'blow_count': 1, 'approach_speed_m_s': 0.1}}}
CONTROLLERS = ('conventional', 'two_dof')


@pytest.fixture(scope='module')
def family(tmp_path_factory):
    path = tmp_path_factory.mktemp('family') / 'tiny.yaml'
    path.write_text(yaml.safe_dump(TINY))
    config = load_config(CONFIG)
    return config, load_family(path).members(config['drive_sim']['control_period_s'])


@pytest.fixture(scope='module')
def in_process(family):
    config, members = family
    return evaluate_family(config, members, CONTROLLERS, jobs=1)


@pytest.fixture(scope='module')
def client():
    with dask_client(3) as c:
        yield c


def _die_once(marker, member, task):
    """Run ``task``; the first time it is ``member``'s, kill this worker process."""
    if task[1] == member and not os.path.exists(marker):
        with open(marker, 'w') as f:
            f.write(str(os.getpid()))
        os._exit(1)
    return run_member(task)


def test_batch_size_gives_each_worker_several_tasks():
    assert batch_size(72, 2) == 9          # 8 tasks: 4 per worker
    assert batch_size(6, 3) == 1
    assert batch_size(3000, 2) == 32       # capped: 94 tasks of ~20 s
    assert batch_size(1, 8) == 1


def test_dask_equals_in_process(family, in_process, client):
    config, members = family
    doc = evaluate_family(config, members, CONTROLLERS, client=client)
    assert doc['failed'] == [] and in_process['failed'] == []
    assert doc['jobs'] == 3 and doc['runs'] == 6 and doc['batch'] == 1
    assert [m['name'] for m in doc['members']] == ['tiny_000', 'tiny_001', 'tiny_002']
    assert doc['members'] == in_process['members']
    assert doc['summary'] == in_process['summary']


def test_progress_counts_every_run_once(family, client):
    config, members = family
    seen = []
    evaluate_family(config, members[:2], CONTROLLERS, client=client,
                    progress=lambda done, total, r, t: seen.append(
                        (done, total, r['member'], r['controller'])))
    assert [s[:2] for s in seen] == [(i, 4) for i in range(1, 5)]
    assert sorted(s[2:] for s in seen) == [(m, c) for m in ('tiny_000', 'tiny_001')
                                           for c in CONTROLLERS]


def test_a_failing_member_is_reported_not_lost(family, in_process, client):
    config, members = family
    name, params, document = members[1]
    broken = copy.deepcopy(document)
    broken['scenario']['mallet']['mass_kg'] = -0.3
    members = [members[0], (name, params, broken), members[2]]
    for doc in (evaluate_family(config, members, CONTROLLERS, client=client),
                evaluate_family(config, members, CONTROLLERS, jobs=1)):
        assert [(f['member'], f['controller']) for f in doc['failed']] == [
            ('tiny_001', 'conventional'), ('tiny_001', 'two_dof')], doc['failed']
        assert all('mass_kg' in f['error'] and '\n' not in f['error'] for f in doc['failed'])
        assert [m['name'] for m in doc['members']] == ['tiny_000', 'tiny_002']
        assert doc['members'] == [in_process['members'][0], in_process['members'][2]]
        doc['family'] = {'name': 'tiny'}
        assert '**2 of 6 runs failed**' in scorecard_markdown(doc)


def test_a_worker_that_dies_is_retried(family, in_process, tmp_path):
    config, members = family
    marker = tmp_path / 'died'
    with dask_client(2) as c:
        doc = evaluate_family(config, members, CONTROLLERS, client=c,
                              run=functools.partial(_die_once, str(marker), 'tiny_001'))
    assert marker.exists()   # a worker process did exit in the middle of the family
    assert doc['failed'] == []
    assert doc['members'] == in_process['members']


def test_a_scheduler_that_does_not_answer_is_an_error_within_10_s():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    with pytest.raises(SchedulerError, match=f'tcp://127.0.0.1:{port}'):
        with dask_client(1, f'tcp://127.0.0.1:{port}', timeout_s=3.0):
            pass
    assert time.monotonic() - t0 < 10.0
