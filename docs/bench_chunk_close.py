"""Print what a chunk close costs the recorder's thread: in one call, and in two halves.

Run from the workspace root with the workspace sourced, on any recorded bag
(``chisel graph --out OUT`` writes one to OUT/bag), about ten seconds:

    python docs/bench_chunk_close.py OUT/bag [--size 32768] [--closes 200] [--runs 3]

The bag's messages are written again, in order, into a deferred ``BagWriter``
(the recorder's form, 4 MiB chunk limit); every ``--size`` bytes of messages
a chunk is closed, either in one call (``flush(sync=False)``: mcap's close,
its compression included) or in two halves (``begin_chunk_close``, 0.5 ms
for the compressing thread, ``finish_chunk_close``: only the halves are timed).
Medians of ``--closes`` closes per run, each run both ways (docs/results.md,
"The chunk close in two halves"). A measurement script, not part of a package.
"""

import argparse
import statistics
import tempfile
import time

from chisel_bag.reader import read_messages
from chisel_bag.writer import BagWriter


def _run(messages, halves, size, closes):
    """Return the medians [us] of the close (one call) or of its halves, and the late ones."""
    with tempfile.TemporaryDirectory() as scratch:
        writer = BagWriter(f'{scratch}/bag', chunk_size=4 << 20, flush_interval_s=None,
                           deferred_io=True)
        for topic, type_name in dict((m.topic, m.type_name) for m in messages).items():
            writer.add_topic(topic, type_name)
        stream = (m for _ in iter(int, 1) for m in messages)
        t_ns, first, second, late = time.time_ns(), [], [], []
        for k in range(closes):
            written = 0
            while written < size:
                message = next(stream)
                t_ns += 1000
                writer.write(message.topic, message.data, t_ns)
                written += len(message.data)
            if halves:
                t0 = time.perf_counter_ns()
                writer.begin_chunk_close()
                first.append(time.perf_counter_ns() - t0)
                time.sleep(5e-4)
                t0 = time.perf_counter_ns()
                done = writer.finish_chunk_close()
                second.append(time.perf_counter_ns() - t0)
                if not done:  # not compressed in 0.5 ms: counted, then waited for
                    late.append(k)
                    writer.finish_chunk_close(wait=True)
            else:
                t0 = time.perf_counter_ns()
                writer.flush(sync=False)
                first.append(time.perf_counter_ns() - t0)
            if k % 50 == 0:
                writer.sync()
        writer.close()
    return [statistics.median(x) / 1e3 for x in (first, second) if x] + [len(late)]


def main():
    """Print one line per run: the close in one call, then its two halves."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('bag')
    parser.add_argument('--size', type=int, default=32 * 1024)
    parser.add_argument('--closes', type=int, default=200)
    parser.add_argument('--runs', type=int, default=3)
    args = parser.parse_args()
    messages = list(read_messages(args.bag))
    for _ in range(args.runs):
        one, _ = _run(messages, False, args.size, args.closes)
        begin, finish, late = _run(messages, True, args.size, args.closes)
        print(f'{args.size // 1024} KiB close: one call {one:.0f} us; '
              f'halves: begin {begin:.1f} us, finish {finish:.1f} us'
              f' ({late} of {args.closes} not compressed after 0.5 ms)')


if __name__ == '__main__':
    main()
