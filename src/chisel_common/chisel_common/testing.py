"""Helpers of the test suites: independent references, and a DDS domain of their own.

A discrete block driven by a held (zero-order-hold) input must equal the
continuous block driven by that piecewise-constant input at every sample
instant. For an LTI block the latter is a superposition of shifted analytic
step responses, which is what :func:`held_input_response` computes; it shares
no code with the discretization under test.

Test sessions that talk DDS must not hear each other: ``colcon test`` runs two
packages' suites at once, and two people (or a fresh clone and a hand-run test)
may run suites side by side on one machine. :func:`claim_dds_domain` gives the
calling process a ``ROS_DOMAIN_ID`` no other claiming process holds.

A node test in one process (the node's callbacks called by hand) reads what
the node published with :class:`RawListener`, over real DDS.

A run started in the background by a shell without job control (``nohup make
test &`` in a script) inherits SIGINT ignored, and so would every process it
starts: :func:`sigint_interrupts` (a session's) and :func:`default_sigint` (a
child's ``preexec_fn``) put SIGINT back to its default for tests of what a
SIGINT does. :func:`free_udp_port` gives a loopback UDP port for a test's
sockets. :func:`node_without_numba` builds a node in a fresh interpreter with
numba unavailable, for the compiled cores' fallback.
"""

import contextlib
import fcntl
import os
from pathlib import Path
import random
import signal
import socket
import subprocess
import sys
import tempfile

import numpy as np

__all__ = ['RawListener', 'claim_dds_domain', 'default_sigint', 'free_udp_port',
           'held_input_response', 'node_without_numba', 'sigint_interrupts']

# (domain, open lock file descriptor) of this process, once claimed.
_CLAIMED = []


def held_input_response(step_response, inputs, dt_s):
    """Continuous response at ``t_k = k dt`` to an input held over each period.

    Parameters
    ----------
    step_response : callable
        ``s(t)``: the analytic unit-step response from rest, vectorized, with
        ``s(t) = 0`` for ``t <= 0``.
    inputs : array_like, shape (N,)
        Input value held on ``[t_j, t_{j+1})``.
    dt_s : float

    Returns
    -------
    numpy.ndarray, shape (N,)
        ``y(t_k) = sum_j (u_j - u_{j-1}) s(t_k - t_j)``, ``u_{-1} = 0``.
    """
    u = np.asarray(inputs, dtype=float)
    n = u.size
    jumps = np.diff(u, prepend=0.0)
    k = np.arange(n)
    lags = (k[:, None] - k[None, :]) * dt_s
    s = np.where(lags > 0.0, step_response(np.maximum(lags, 0.0)), 0.0)
    return s @ jumps


def claim_dds_domain(first=100, last=199, lock_dir=None):
    """Give this process a DDS domain in ``first..last`` that no other claimer holds.

    Each domain is a lock file in ``lock_dir`` (default
    ``<tmp>/chisel-dds-domains``); the process takes the first free one in a
    random order with ``flock`` and keeps it until it exits (the kernel
    releases it then, also on SIGKILL). It sets ``ROS_DOMAIN_ID`` and
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` in ``os.environ``, so every
    node and child process the session starts uses it. A second call returns
    the domain already held.

    Raises
    ------
    RuntimeError
        If every domain of the range is held.
    """
    if _CLAIMED:
        return _CLAIMED[0][0]
    directory = Path(lock_dir or Path(tempfile.gettempdir()) / 'chisel-dds-domains')
    directory.mkdir(parents=True, exist_ok=True)
    domains = list(range(first, last + 1))
    random.shuffle(domains)
    for domain in domains:
        fd = os.open(directory / f'{domain}.lock', os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _CLAIMED.append((domain, fd))
        os.environ['ROS_DOMAIN_ID'] = str(domain)
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        return domain
    raise RuntimeError(f'no free DDS domain in {first}-{last}: every lock in {directory}'
                       ' is held')


class RawListener:
    """A node of rclpy's default context that keeps one topic's messages as bytes.

    For tests that drive a node in the same process: ``wait_for`` spins the
    listener until a condition holds (the node's publisher matched, enough
    messages in ``messages``). rclpy is imported here, so this module stays
    usable without it. A context manager: leaving it destroys the node.
    """

    def __init__(self, msg_type, topic, depth=1000):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        #: The serialized messages received so far, in order.
        self.messages = []
        self._node = rclpy.create_node('listener')
        self._node.create_subscription(msg_type, topic, self.messages.append, depth, raw=True)
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self._node)

    def wait_for(self, condition, timeout_s=10.0):
        """Spin until ``condition()`` is true or ``timeout_s`` passed; return ``condition()``."""
        import time
        deadline = time.monotonic() + timeout_s
        while not condition() and time.monotonic() < deadline:
            self._executor.spin_once(timeout_sec=0.01)
        return condition()

    def close(self):
        """Stop spinning and destroy the node."""
        self._executor.shutdown()
        self._node.destroy_node()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


@contextlib.contextmanager
def spun_node(name, namespace=None, **kwargs):
    """Yield ``(node, executor)``: a node in an rclpy context of its own, an EventsExecutor.

    The test spins the executor itself (:func:`spin_until`); ``kwargs`` go to
    ``rclpy.create_node``. Leaving it destroys the node and shuts the context down.
    """
    import rclpy
    from rclpy.experimental import EventsExecutor
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node(name, namespace=namespace, context=context, **kwargs)
        executor = EventsExecutor(context=context)
        executor.add_node(node)
        yield node, executor
        executor.remove_node(node)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def spin_until(executors, seconds, until=lambda: False):
    """Spin ``executors`` in turn for ``seconds`` at most, or until ``until()`` is true."""
    import time
    end = time.monotonic() + seconds
    while time.monotonic() < end and not until():
        for executor in executors:
            executor.spin_once(timeout_sec=0.01)


@contextlib.contextmanager
def sigint_interrupts():
    """Give SIGINT Python's default handler while inside (and so its children's default)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def default_sigint():
    """Set SIGINT to its default action: a child's ``preexec_fn``, whatever the parent's."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def free_udp_port():
    """Return a UDP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


# Builds one node in a fresh interpreter and prints what runs its cycle.
_NODE_SHIM = """
import sys
{disable}
import rclpy
rclpy.init(args=['--ros-args', '-p', 'timing_mode:=realtime'])
from {module} import {node_class}
node = {node_class}()
print('core', node.core.kind, node.core.engine, flush=True)
print('numba loaded', any(sys.modules.get(m) is not None for m in ('numba', 'llvmlite')),
      flush=True)
node.destroy_node()
rclpy.try_shutdown()
"""

# Makes every ahead-of-time kernel module (``<package>._*_aot``) unimportable.
_NO_AOT = """
class _NoAheadOfTime:
    def find_spec(self, name, path, target=None):
        if name.rpartition('.')[2].endswith('_aot'):
            raise ModuleNotFoundError(f'No module named {name!r}', name=name)
sys.meta_path.insert(0, _NoAheadOfTime())
"""


def node_without_numba(module, node_class, how):
    """Build ``module.node_class`` in a new Python process without numba; return the run.

    ``how``:

    - ``'import_fails'``: numba and the package's ahead-of-time kernel module
      made unimportable (the node must run its Python core);
    - ``'env_disables'``: ``CHISEL_NUMBA=0`` (the same);
    - ``'aot_only'``: numba made unimportable, the ahead-of-time module as
      built (an installed package runs it).

    The node's process prints ``core <kind> <engine>`` and ``numba loaded
    <bool>`` (numba or llvmlite imported) on its stdout; the
    :class:`subprocess.CompletedProcess` has stdout and stderr as text.
    """
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.pop('CHISEL_NUMBA', None)
    if how == 'env_disables':
        env['CHISEL_NUMBA'] = '0'
        disable = 'pass'
    elif how == 'import_fails':
        disable = "sys.modules['numba'] = None" + _NO_AOT
    elif how == 'aot_only':
        disable = "sys.modules['numba'] = None"
    else:
        raise ValueError(f"how must be 'import_fails', 'env_disables' or 'aot_only', got {how!r}")
    code = _NODE_SHIM.format(disable=disable, module=module, node_class=node_class)
    return subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          env=env, timeout=120)


def build_aot(kernel_module, directory):
    """Build ``kernel_module``'s ahead-of-time module in ``directory`` as setup.py does; load it.

    Returns the loaded extension module (:func:`chisel_common.aot.compile_module`;
    a package's sources have none, its install has).
    """
    import importlib.util

    from chisel_common import aot
    path = aot.compile_module(kernel_module, directory)
    spec = importlib.util.spec_from_file_location(kernel_module.AOT[0], path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
