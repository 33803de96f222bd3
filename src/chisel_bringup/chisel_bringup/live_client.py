"""A Foxglove WebSocket client: subscribes to every channel, counts (docs/design.md, "Live view").

``python -m chisel_bringup.live_client ws://127.0.0.1:8765 SECONDS [--advertised-only]``
is the one client of ``chisel bench --live``: it connects (again every 0.1 s
until the server is up, at most ``--wait`` seconds), subscribes to every
advertised channel, counts messages and bytes per topic for ``SECONDS`` (or
until the server closes, the end of a run), and prints one JSON object:
``{"channels": [advertised channel, ...], "topics": {topic: {"messages",
"bytes", "first_ns", "last_ns"}}, "error": null, "closed_by_server": bool}``.
With ``--advertised-only`` it leaves as soon as the channels are advertised.

The protocol (Foxglove WebSocket protocol v1, the subprotocol foxglove-sdk
0.30 accepts, ``foxglove.sdk.v1``): the server's JSON ``advertise`` lists the
channels, the client's JSON ``subscribe`` names them, and each message arrives
as a binary frame: opcode 1, subscription id (uint32 LE), log time (uint64 LE
ns), the payload (here the CDR bytes, counted, not decoded). The client is
tornado's WebSocket client (tornado is pinned in requirements.txt).
"""

import argparse
import asyncio
import json
import struct
import sys
import time

__all__ = ['SUBPROTOCOL', 'watch', 'main']

#: The subprotocol foxglove-sdk 0.30 accepts (the v1 messages under the SDK's name).
SUBPROTOCOL = 'foxglove.sdk.v1'
_MESSAGE_DATA = 1
_HEADER = struct.Struct('<BIQ')


async def _connect(url, wait_s):
    from tornado.websocket import websocket_connect
    deadline = time.monotonic() + wait_s
    while True:
        try:
            return await websocket_connect(url, subprotocols=[SUBPROTOCOL])
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.1)


async def _watch(url, seconds, advertised_only, wait_s):
    conn = await _connect(url, wait_s)
    channels, topics, by_subscription = [], {}, {}
    end = None
    try:
        while True:
            timeout = None if end is None else end - time.monotonic()
            if timeout is not None and timeout <= 0:
                break
            try:
                frame = await asyncio.wait_for(conn.read_message(), timeout)
            except asyncio.TimeoutError:
                break
            if frame is None:
                # The end of a run once subscribed; before, the server refused us.
                error = None if end is not None else f'closed by the server ({conn.close_code})'
                return {'channels': channels, 'topics': topics, 'error': error,
                        'closed_by_server': True}
            if isinstance(frame, bytes):
                if len(frame) < _HEADER.size or frame[0] != _MESSAGE_DATA:
                    continue
                _, sub, _ = _HEADER.unpack_from(frame)
                topic = by_subscription.get(sub)
                if topic is None:
                    continue
                now = time.time_ns()
                entry = topics.setdefault(topic, {'messages': 0, 'bytes': 0,
                                                  'first_ns': now, 'last_ns': now})
                entry['messages'] += 1
                entry['bytes'] += len(frame) - _HEADER.size
                entry['last_ns'] = now
                continue
            op = json.loads(frame)
            if op.get('op') != 'advertise':
                continue
            new = op.get('channels', [])
            channels.extend(new)
            if advertised_only:
                return {'channels': channels, 'topics': topics, 'error': None,
                        'closed_by_server': False}
            subscriptions = []
            for ch in new:
                sub = len(by_subscription) + 1
                by_subscription[sub] = ch['topic']
                subscriptions.append({'id': sub, 'channelId': ch['id']})
            await conn.write_message(json.dumps({'op': 'subscribe',
                                                 'subscriptions': subscriptions}))
            if end is None:
                end = time.monotonic() + seconds
    finally:
        conn.close()
    return {'channels': channels, 'topics': topics, 'error': None, 'closed_by_server': False}


def watch(url, seconds, advertised_only=False, wait_s=60.0):
    """Subscribe to every channel of ``url`` for ``seconds``; return the counts (module doc).

    Raises
    ------
    OSError
        If no server answers within ``wait_s``.
    """
    return asyncio.run(_watch(url, seconds, advertised_only, wait_s))


def main(argv=None):
    """Run the client; print its JSON summary (exit code 2 if no server answered)."""
    parser = argparse.ArgumentParser(prog='live_client', description=__doc__.splitlines()[0])
    parser.add_argument('url')
    parser.add_argument('seconds', type=float)
    parser.add_argument('--advertised-only', action='store_true')
    parser.add_argument('--wait', type=float, default=60.0, metavar='S')
    args = parser.parse_args(argv)
    try:
        summary = watch(args.url, args.seconds, args.advertised_only, args.wait)
    except OSError as exc:
        print(f'live_client: {args.url}: {exc.strerror or exc}', file=sys.stderr)
        return 2
    print(json.dumps(summary), flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
