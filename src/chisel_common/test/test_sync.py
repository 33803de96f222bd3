"""StampJoin and TickSchedule: the nodes' timing rules, without ROS."""

import pytest

from chisel_common import topics
from chisel_common.sync import HaltWatch, StampJoin, TickSchedule


def test_lockstep_join_releases_complete_stamps_in_order():
    join = StampJoin(('state', 'wrench'))
    assert join.put('wrench', 1, 'f1') == []       # sample 1 ahead of its state
    assert join.put('wrench', 2, 'f2') == []
    assert join.put('state', 1, 'x1') == [(1, ('x1', 'f1'))]
    assert join.put('state', 2, 'x2') == [(2, ('x2', 'f2'))]
    assert join.pending() == 0


def test_lockstep_join_waits_for_the_oldest_stamp_of_the_first_input():
    join = StampJoin(('state', 'reference', 'feedforward'))
    join.put('state', 0, 'x0')
    join.put('reference', 0, 'r0')
    assert join.put('state', 1, 'x1') == []
    join.put('reference', 1, 'r1')
    join.put('feedforward', 1, 'v1')
    # Stamp 1 is complete, but stamp 0 (older) is not: nothing is released early.
    assert join.put('state', 2, 'x2') == []
    assert join.put('feedforward', 0, 'v0') == [(0, ('x0', 'r0', 'v0')), (1, ('x1', 'r1', 'v1'))]
    assert join.dropped == 0


def test_realtime_join_takes_the_newest_pair_and_drops_older():
    join = StampJoin(('reference', 'feedforward'), newest_only=True)
    join.put('reference', 1, 'r1')
    join.put('reference', 2, 'r2')
    join.put('feedforward', 3, 'v3')
    assert join.put('feedforward', 2, 'v2') == [(2, ('r2', 'v2'))]
    # r1 and its missing partner are gone; v3 waits for r3.
    assert join.dropped == 1 and join.pending() == 1
    assert join.put('reference', 3, 'r3') == [(3, ('r3', 'v3'))]


def test_realtime_join_clears_when_a_partner_stops():
    join = StampJoin(('reference', 'feedforward'), newest_only=True, max_pending=5)
    for t in range(6):
        join.put('reference', t, t)
    assert join.pending() == 0 and join.dropped == 6


def test_realtime_join_releases_the_newest_complete_stamp_of_any_arrival_order():
    # Losses, reordering, late and repeated stamps against the rule itself:
    # after each value, the newest stamp every input has is released and every
    # older value dropped; with none complete, more than max_pending clear all.
    import random
    rng = random.Random(3)
    join = StampJoin(('reference', 'feedforward'), newest_only=True, max_pending=6)
    buffers, dropped, released = {'reference': {}, 'feedforward': {}}, 0, 0
    for step in range(5000):
        name = rng.choice(('reference', 'feedforward'))
        t = step // 2 + rng.choice((0, 0, 0, -1, -3, 2, 9))
        got = join.put(name, t, (name, step))
        buffers[name][t] = (name, step)
        common = set(buffers['reference']) & set(buffers['feedforward'])
        want = []
        if common:
            newest = max(common)
            want = [(newest, (buffers['reference'].pop(newest),
                              buffers['feedforward'].pop(newest)))]
            for b in buffers.values():
                for old in [s for s in b if s < newest]:
                    del b[old]
                    dropped += 1
        elif sum(map(len, buffers.values())) > 6:
            dropped += sum(map(len, buffers.values()))
            for b in buffers.values():
                b.clear()
        assert got == want, step
        released += len(got)
    assert join.dropped == dropped and join.pending() == sum(map(len, buffers.values()))
    assert released > 500 and dropped > 100  # both paths ran, many times


def test_join_rejects_duplicate_inputs():
    with pytest.raises(ValueError, match='distinct'):
        StampJoin(('a', 'a'))


def test_ticks_run_on_absolute_deadlines_and_count_late_ones():
    s = TickSchedule(1_000_000)
    s.start(10_000_000)
    assert list(s.due(10_000_000)) == [0]
    assert list(s.due(10_400_000)) == []          # early wake-up: nothing due
    assert list(s.due(11_000_050)) == [1]
    # The timer slept through ticks 2 and 3: both caught up, counted late.
    assert list(s.due(14_200_000)) == [2, 3, 4]
    assert s.late_ticks == 2 and s.next_k == 5
    assert s.time_of(4) == 14_000_000 and s.next_deadline() == 15_000_000


def test_ticks_do_not_drift():
    s = TickSchedule(1_000_000)
    s.start(0)
    now = 0
    s.due(now)
    for _ in range(10_000):
        now += 1_000_037  # a timer that is always 37 ns late still stays on the grid
        s.due(now)
    assert s.time_of(s.next_k - 1) == (s.next_k - 1) * 1_000_000
    assert s.late_ticks == 0


def test_tick_schedule_needs_a_start():
    with pytest.raises(RuntimeError, match='start'):
        TickSchedule(1000).due(0)
    with pytest.raises(ValueError, match='period_ns'):
        TickSchedule(0)


def test_halt_watch_times_a_halt_from_its_first_report_and_reports_its_length():
    watch = HaltWatch()
    assert not watch.halted and not watch.longer_than(10, 0)
    assert watch.update(False, 'halted: no command', 1_000) is None
    assert watch.update(False, 'halted: still', 5_000) is None   # a repeat keeps the start
    assert watch.halted and watch.since_ns == 1_000 and watch.reason == 'halted: still'
    assert watch.longer_than(51_001, 50_000) and not watch.longer_than(51_000, 50_000)
    assert watch.update(True, 'following /chisel/admittance', 61_000) == 60_000
    assert not watch.halted and watch.reason == '' and not watch.longer_than(10**9, 0)
    assert watch.update(True, 'following', 70_000) is None        # no halt to end


def test_a_quiet_topic_is_named_with_its_publisher():
    assert topics.quiet(topics.JOINT_STATES, 3_456_000) == \
        'no /chisel/drive/joint_states from /chisel/drive_sim for 3.5 ms'
