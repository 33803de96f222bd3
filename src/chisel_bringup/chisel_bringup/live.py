"""The live view's Foxglove WebSocket server, without ROS (docs/design.md, "Live view").

:class:`LiveServer` wraps a ``foxglove-sdk`` WebSocket server (the role
``foxglove_bridge`` plays in C++): one ``ros2msg``/``cdr`` channel a topic, whose
schema is the ``ros2msg`` definition the bag writer stores
(:func:`chisel_bag.definitions.message_definition`), and whose messages are
the serialized bytes as received, no re-encoding. The SDK runs the server on
threads of its own (a Rust tokio runtime; they take the GIL only to log);
:meth:`LiveServer.log` hands bytes to it without waiting for any client: each
client has an outbox of ``message_backlog`` messages, and a client that does
not keep up loses messages (the SDK logs "outbox for client ... full").

The SDK logs a message that is no protocol message and keeps the client;
:class:`BadClientGuard` disconnects such a client (one log line), so a broken
or hostile client cannot fill the log for ever.
"""

import logging
import os
import re
import socket

from chisel_bag.definitions import message_definition
from chisel_common import topics

__all__ = ['LIVE_TOPICS', 'DEFAULT_PORT', 'DEFAULT_HOST', 'DEFAULT_BACKLOG', 'LiveError',
           'LiveServer', 'BadClientGuard', 'shutdown_connection', 'port_in_use', 'BRIDGE_NODE',
           'with_bridge']

#: What the live view streams: the signal topics, /diagnostics and the drive status.
LIVE_TOPICS = topics.GRAPH_TOPICS + (topics.DIAGNOSTICS, topics.DRIVE_STATUS)
#: The port Foxglove's app and foxglove_bridge use by default.
DEFAULT_PORT = 8765
DEFAULT_HOST = '127.0.0.1'
#: Messages buffered per client before messages are dropped: about 0.17 s of
#: the graph's six 1 kHz signal topics (6000 messages/s).
DEFAULT_BACKLOG = 1024
#: ``(package, executable, node name)`` of the bridge (as graph.NODES).
BRIDGE_NODE = ('chisel_bringup', 'foxglove_bridge', 'foxglove_bridge')

_SDK_LOGGER = 'foxglove'
_INVALID = re.compile(r'Invalid message from (\S+):(\d+): (.*)')
#: Logged for each message the SDK fails to send to a client that has gone
#: (a backlog of them once a slow client drops): one line a client is enough.
_SEND_FAILED = re.compile(r'Error sending message to client (\S+:\d+): ')


class LiveError(RuntimeError):
    """The server cannot start (one line: the port is in use, the host is unknown)."""


class BadClientGuard(logging.Handler):
    """Passes the SDK's log records on, and disconnects a client that sent no protocol message.

    Of the SDK's "Error sending message to client ..." records only a client's
    first is passed on.

    Parameters
    ----------
    port : int
        The server's port: only connections to it are shut down.
    emit_line : callable
        ``emit_line(level, text)`` with a :mod:`logging` level, for each record.
    """

    def __init__(self, port, emit_line):
        super().__init__(logging.INFO)
        self.port = int(port)
        self._emit_line = emit_line
        self._dropped = set()
        self._send_failed = set()
        #: Clients disconnected so far (``'host:port'``).
        self.disconnected = []

    def emit(self, record):
        """Forward one SDK record; on "Invalid message from HOST:PORT", shut that connection."""
        text = record.getMessage()
        if text.startswith('Unregistered client '):  # its port may come back
            self._send_failed.discard(text.removeprefix('Unregistered client ').strip())
        failed = _SEND_FAILED.match(text)
        if failed is not None:
            if failed.group(1) in self._send_failed:
                return
            self._send_failed.add(failed.group(1))
            text += ' (further send errors to this client not logged)'
        match = _INVALID.match(text)
        if match is None:
            self._emit_line(record.levelno, text)
            return
        host, port, reason = match.group(1), int(match.group(2)), match.group(3)
        peer = f'{host}:{port}'
        if peer in self._dropped:
            return
        self._dropped.add(peer)
        found = shutdown_connection(self.port, host, port)
        self.disconnected.append(peer)
        what = 'disconnected' if found else 'could not find the connection of'
        self._emit_line(logging.WARNING, f'live view: {what} client {peer}: it sent a message'
                        f' that is no Foxglove WebSocket message ({reason})')


def shutdown_connection(local_port, host, port):
    """Shut down this process's TCP connection ``local_port`` <-> ``host:port``; return if found.

    The SDK has no call to drop a client; shutting its socket down (a
    duplicate of the descriptor, so the SDK's own stays valid) makes the SDK
    read the end of the stream and unregister the client.
    """
    for name in os.listdir('/proc/self/fd'):
        try:
            if not os.readlink(f'/proc/self/fd/{name}').startswith('socket:'):
                continue
            sock = socket.socket(fileno=os.dup(int(name)))
        except OSError:
            continue
        try:
            if sock.family in (socket.AF_INET, socket.AF_INET6) \
                    and sock.type == socket.SOCK_STREAM \
                    and sock.getsockname()[1] == local_port \
                    and sock.getpeername()[:2] == (host.strip('[]'), port):
                sock.shutdown(socket.SHUT_RDWR)
                return True
        except OSError:
            pass
        finally:
            sock.close()
    return False


class LiveServer:
    """A Foxglove WebSocket server with one ``cdr`` channel per topic.

    Parameters
    ----------
    topic_types : dict
        ``{topic: 'pkg/msg/Type'}`` of the channels.
    port : int
        0: any free port (:attr:`port` says which).
    host : str
    message_backlog : int
        Messages buffered per client; when full, its messages are dropped.
    name : str
        The server's name, shown by the client.
    emit_line : callable, optional
        ``emit_line(level, text)`` receives the SDK's log lines (and the
        disconnections); default: the ``logging`` module.

    Raises
    ------
    LiveError
        If the port is in use or the host cannot be bound.
    ValueError
        If a value is out of range or a type has no installed definition.
    """

    def __init__(self, topic_types, port=DEFAULT_PORT, host=DEFAULT_HOST,
                 message_backlog=DEFAULT_BACKLOG, name='chisel', emit_line=None):
        if not 0 <= int(port) <= 65535:
            raise ValueError(f'port must be in [0, 65535], got {port!r}')
        if int(message_backlog) < 1:
            raise ValueError(f'message_backlog must be >= 1, got {message_backlog!r}')
        # foxglove-sdk (a 19 MB extension, ~0.13 s to import): only where a server runs;
        # chisel_bringup.graph imports this module for with_bridge.
        import foxglove

        emit_line = emit_line or (lambda level, text: logging.getLogger('live').log(level, text))
        schemas = {t: foxglove.Schema(name=type_name, encoding='ros2msg',
                                      data=message_definition(type_name).encode())
                   for t, type_name in topic_types.items()}
        # The SDK logs through Python's logging (its first call fixes the level);
        # the handler is attached before, so nothing goes to the root logger.
        sdk_log = logging.getLogger(_SDK_LOGGER)
        sdk_log.propagate = False
        sdk_log.setLevel(logging.INFO)
        for handler in list(sdk_log.handlers):
            if isinstance(handler, BadClientGuard):
                sdk_log.removeHandler(handler)
        # Attached before the server starts: a client may connect at once.
        self.guard = BadClientGuard(port, emit_line)
        sdk_log.addHandler(self.guard)
        try:
            foxglove.set_log_level('INFO')
            # context: this server's channels only (not the SDK's global context).
            self._context = foxglove.Context()
            # The channels before the server: a client connecting at once gets them
            # all in its first advertisement.
            self.channels = {t: foxglove.Channel(t, schema=schema, message_encoding='cdr',
                                                 context=self._context)
                             for t, schema in schemas.items()}
            self._server = foxglove.start_server(
                name=name, host=host, port=int(port), context=self._context,
                message_backlog_size=int(message_backlog))
        except RuntimeError as exc:
            sdk_log.removeHandler(self.guard)
            self.guard = None
            text = str(exc).removeprefix('FoxgloveError: ')
            raise LiveError(f'live view: ws://{host}:{port}: {text}') from None
        self.port = self.guard.port = self._server.port
        self.host = host

    @property
    def url(self):
        """``ws://host:port`` of the server."""
        return f'ws://{self.host}:{self.port}'

    def log(self, topic, data, log_time_ns):
        """Send ``data`` (serialized CDR) on ``topic``'s channel to the subscribed clients."""
        self.channels[topic].base.log(bytes(data), log_time_ns)

    def subscribed(self, topic):
        """Return whether a client is subscribed to ``topic``."""
        return self.channels[topic].has_sinks()

    def close(self):
        """Stop the server (idempotent)."""
        # The server first: what it logs while it stops still goes through the guard
        # (not to logging's last-resort handler, one bare line a record).
        self._server.stop()
        if self.guard is not None:
            logging.getLogger(_SDK_LOGGER).removeHandler(self.guard)
            self.guard = None


def with_bridge(launches, shape):
    """Return ``launches`` (``[(process, nodes)]``) with the bridge added.

    It joins the container that holds the recorder (the operator's side of two
    hosts), or runs as a process of its own beside processes.
    """
    name = BRIDGE_NODE[2]
    if shape == 'processes':
        return [(name, (name,))] + list(launches)
    return [(process, nodes + (name,) if 'recorder' in nodes else nodes)
            for process, nodes in launches]


def port_in_use(port, host=DEFAULT_HOST):
    """Return why a server cannot listen on ``host:port`` (one line), or ``None`` if it can.

    What ``chisel graph --live`` checks before it starts a process; the bridge
    itself fails the same way (exit code 2) if the port is taken in between.
    """
    try:
        with socket.socket(socket.AF_INET6 if ':' in host else socket.AF_INET) as sock:
            # As the server binds: a socket of a closed connection (TIME_WAIT) is no obstacle.
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((host, int(port)))
    except OSError as exc:
        return f'live view: ws://{host}:{port}: {exc.strerror or exc}'
    return None
