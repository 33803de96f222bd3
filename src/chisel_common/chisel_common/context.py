"""What a node is handed by the process it runs in: :class:`ProcessContext`.

:func:`chisel_common.process.run_nodes` builds one context per process and
hands it to every node factory (``factory(process_context=...)``); a node
executable (``ros2 run``) goes through it too. A node a test builds directly
(``AdmittanceNode()``) gets ``ProcessContext()``: no control loop, no
intra-process delivery, plain rcl timers and DDS for every link. The node creates its hot-path
publishers, subscriptions and periodic callbacks through the context, so what
the process gives it decides how they are made, and nothing else does.
"""

from rclpy.node import Node

from chisel_common.intra_process import IntraProcessPublisher, ServedSubscription
from chisel_common.node_log import NodeLog
from chisel_common.params import NAMESPACE
from chisel_common.qos import GUARD_QOS

__all__ = ['ProcessContext', 'GraphNode']


class ProcessContext:
    """The control loop and the intra-process delivery of one process (either may be None).

    Parameters
    ----------
    loop : chisel_common.loop.ControlLoop, optional
        The process's control loop: periodic callbacks run on it, idle work
        (diagnostics, the recorder's writes) between its cycles. ``None``: rcl
        timers, as for a node a test builds.
    intra_process : chisel_common.intra_process.IntraProcess, optional
        Delivery of the signal topics between this process's nodes past DDS
        (realtime). Needs ``loop``, which drains it. ``None``: DDS throughout.

    Raises
    ------
    ValueError
        If ``intra_process`` is given without ``loop``.
    """

    def __init__(self, loop=None, intra_process=None):
        if intra_process is not None and loop is None:
            raise ValueError('intra_process: needs a loop to deliver its messages')
        self.loop = loop
        self.intra_process = intra_process

    def hidden_subscribers(self, topic):
        """Return how many subscribers of ``topic`` here have no DDS reader (the barrier's)."""
        intra = self.intra_process
        return 0 if intra is None else intra.hidden_subscribers(topic)

    def publisher(self, node, msg_type, topic, qos):
        """``node.create_publisher`` of the hot path; intra-process where this process serves.

        The nodes publish serialized messages (``chisel_common.wire``) on it.
        """
        pub = node.create_publisher(msg_type, topic, qos)
        intra = self.intra_process
        if intra is not None and intra.serves(node, topic):
            return IntraProcessPublisher(pub, intra)
        return pub

    def subscribe(self, node, msg_type, topic, callback, qos, raw=False, guarded=False):
        """``node.create_subscription`` whose calls the process's control loop counts.

        The loop runs idle work only when no subscription callback is ready; a
        callback made here tells it one ran. A raw subscription to a topic
        that this process publishes is served by the intra-process delivery in
        realtime; ``guarded``: the caller guards the topic with a
        :class:`~chisel_common.guards.PublisherGuard`, which needs a DDS
        reader to count the publishers (returned).
        """
        loop = self.loop
        if loop is None:
            return node.create_subscription(msg_type, topic, callback, qos, raw=raw)

        def counted(msg):
            loop.activity += 1
            callback(msg)
        if loop.cpu_account is not None:
            counted = loop.cpu_account.wrap(f'{node.get_name()} {topic}', counted)
        intra = self.intra_process
        if raw and intra is not None and intra.serves(node, topic):
            intra.add_subscriber(topic, counted, hidden=not guarded)
            if not guarded:
                return ServedSubscription(topic)
            return node.create_subscription(msg_type, topic, lambda data: None, GUARD_QOS,
                                            raw=True)
        return node.create_subscription(msg_type, topic, counted, qos, raw=raw)

    def create_timer(self, node, period_s, callback, order=0):
        """Create a periodic callback: on the process's control loop, else an rcl timer.

        Both have ``cancel()``, ``timer_period_ns`` and
        ``current_deadline_ns(now)``; loop timers of one period fire in the
        same wake-up, in ``order``.
        """
        if self.loop is not None:
            account = self.loop.cpu_account
            if account is not None:
                name = getattr(callback, '__name__', 'timer')
                callback = account.wrap(f'{node.get_name()} timer {name}', callback)
            return self.loop.create_timer(period_s, callback, order)
        return _RclTimer(node, period_s, callback)


class _RclTimer:
    """An rcl timer with the :class:`~chisel_common.loop.LoopTimer` interface (no loop)."""

    def __init__(self, node, period_s, callback):
        self._timer = node.create_timer(period_s, callback)

    @property
    def timer_period_ns(self):
        """Period [ns]; assigning changes it."""
        return self._timer.timer_period_ns

    @timer_period_ns.setter
    def timer_period_ns(self, value):
        self._timer.timer_period_ns = int(value)

    def current_deadline_ns(self, now_ns):
        """Deadline [ns] of the call in progress (the one before the next)."""
        return now_ns + (self._timer.time_until_next_call() or 0) - self._timer.timer_period_ns

    def cancel(self):
        """Stop calling."""
        self._timer.cancel()

    def postpone(self, until_ns):
        """Do nothing: an rcl timer keeps its period (a node a test builds)."""


class GraphNode(Node):
    """An rclpy node of the chisel graph, holding the process context it was handed.

    Parameters
    ----------
    name : str
    process_context : ProcessContext, optional
        What the process hands the node (:func:`~chisel_common.process.run_nodes`
        calls each factory with ``process_context=``). ``None`` (a test builds
        the node): ``ProcessContext()``, no control loop, rcl timers, DDS for
        every link. (Not ``context``: :class:`rclpy.node.Node` owns that name.)
    **kwargs
        Passed to :class:`rclpy.node.Node`; ``namespace`` defaults to ``/chisel``.

    Attributes
    ----------
    process_context : ProcessContext
    log : chisel_common.node_log.NodeLog
        The node's logger, with throttling for the 1 kHz paths.
    """

    def __init__(self, name, process_context=None, **kwargs):
        kwargs.setdefault('namespace', NAMESPACE)
        super().__init__(name, **kwargs)
        self.process_context = (process_context if process_context is not None
                                else ProcessContext())
        self.log = NodeLog(self.get_logger())
