"""What a node is handed by the process it runs in: :class:`ProcessContext`.

:func:`chisel_common.process.run_nodes` builds one context per process and
hands it to every node factory (``factory(process_context=...)``); a node
executable (``ros2 run``) goes through it too. A node a test builds directly
(``AdmittanceNode()``) gets ``ProcessContext()``: no control loop, no
intra-process delivery, plain rcl timers and DDS for every link. The node creates its hot-path
publishers, subscriptions and periodic callbacks through the context, so what
the process gives it decides how they are made, and nothing else does.
"""

import collections
import time

from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.node import Node

from chisel_common.intra_process import IntraProcessPublisher, ServedSubscription
from chisel_common.node_log import NodeLog
from chisel_common.node_params import StartupError
from chisel_common.params import NAMESPACE, ParameterError, ParamSpec
from chisel_common.qos import GUARD_QOS

__all__ = ['ProcessContext', 'PolledSubscription', 'GraphNode', 'ManagedGraphNode',
           'AUTOSTART']

#: The managed nodes' read-only ``autostart`` parameter (docs/design.md, "Managed nodes").
AUTOSTART = ParamSpec(
    'autostart', True,
    'Managed node: the process that runs it (its executable, the container, chisel graph)'
    ' configures and activates it at start, and deactivates and shuts it down at the end;'
    ' false: it starts unconfigured and waits for lifecycle transitions'
    ' (ros2 lifecycle set).', read_only=True)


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
        (realtime and lock-step). Needs ``loop``, which drains it. ``None``: DDS throughout.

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
        # What each node made here that rclpy does not own: loop timers and
        # intra-process subscribers, released by release(node).
        self._owned = collections.defaultdict(list)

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

    def subscribe(self, node, msg_type, topic, callback, qos, raw=False, guarded=False,
                  background=False):
        """``node.create_subscription`` whose calls the process's control loop counts.

        The loop runs idle work only when no subscription callback is ready; a
        callback made here tells it one ran. A raw subscription to a topic
        that this process publishes is served by the intra-process delivery;
        ``guarded``: the caller guards the topic with a
        :class:`~chisel_common.guards.PublisherGuard`, which needs a DDS
        reader to count the publishers (returned); ``background``: an observer
        of the topic (the recorder), served after the cycle's own callbacks
        (:class:`~chisel_common.intra_process.IntraProcess`).

        Once :meth:`release` has run for ``node`` the callback is not called
        again: rclpy's EventsExecutor still delivers a message it queued
        before the subscription was destroyed (in a lifecycle cleanup, while
        commands flow), and the callback would then find its node's driver
        gone (a drive process died so on ``cleanup``, test_lifecycle.py).
        """
        loop = self.loop
        alive = [True]
        self._owned[node].append(lambda: alive.__setitem__(0, False))
        if loop is None:
            def live(msg):
                if alive[0]:
                    callback(msg)
            return node.create_subscription(msg_type, topic, live, qos, raw=raw)

        def counted(msg):
            if not alive[0]:
                return
            loop.activity += 1
            callback(msg)
        if loop.cpu_account is not None:
            counted = loop.cpu_account.wrap(f'{node.get_name()} {topic}', counted)
        intra = self.intra_process
        if raw and intra is not None and intra.serves(node, topic):
            intra.add_subscriber(topic, counted, hidden=not guarded, background=background)
            self._owned[node].append(
                lambda: intra.remove_subscriber(topic, counted, hidden=not guarded))
            if not guarded:
                return ServedSubscription(topic)
            return node.create_subscription(msg_type, topic, lambda data: None, GUARD_QOS,
                                            raw=True)
        return node.create_subscription(msg_type, topic, counted, qos, raw=raw)

    def polled_subscription(self, node, msg_type, topic, qos):
        """Make a raw subscription the caller takes from on the loop; None where there is none.

        In a process with a control loop, for a topic this process does not
        serve intra-process: its DDS reader keeps up to ``qos``'s depth of
        messages and :meth:`PolledSubscription.take` takes all of them in one
        call, each with its reception time, so the executor does not wake for
        each message (the recorder in a process of its own: one wake-up for
        each of its seven topics' messages was most of its CPU, docs/graph.md,
        "Where the recorder runs"). The endpoint on the DDS graph is the
        node's, as a subscription's. ``None`` (subscribe with
        :meth:`subscribe`): no loop, a topic served here, or an rclpy whose
        node does not keep its subscriptions in the list this detaches from.
        """
        intra = self.intra_process
        if self.loop is None or (intra is not None and intra.serves(node, topic)):
            return None
        if not isinstance(getattr(node, '_subscriptions', None), list):
            return None
        made = []

        def dispatched(msg):
            made[0].dispatched += 1  # never, once detached (counted, not raised: a test's)
        sub = node.create_subscription(msg_type, topic, dispatched, qos, raw=True)
        made.append(PolledSubscription(node, sub))
        self._owned[node].append(made[0].destroy)
        return made[0]

    def taken_subscription(self, node, msg_type, topic, callback, qos, poll=True):
        """Subscribe ``callback`` to ``topic`` (raw); return ``take()``, called before each use.

        With ``poll`` and where :meth:`polled_subscription` makes one (a loop,
        the topic not served here), the messages wait in the DDS reader and
        ``take()`` calls ``callback(data, rx_ns)`` for each, in reception
        order, with its reception time: no executor wake-up per message (a
        latest-value input, the drive's state; docs/graph.md, "Drive states
        taken, not dispatched"). Otherwise the subscription is dispatched
        (:meth:`subscribe`, ``callback(data)``) and ``take()`` does nothing.
        """
        polled = self.polled_subscription(node, msg_type, topic, qos) if poll else None
        if polled is None:
            self.subscribe(node, msg_type, topic, callback, qos, raw=True)
            return _nothing

        def take():
            for data, rx_ns in polled.take():
                callback(data, rx_ns)
        return take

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
            timer = self.loop.create_timer(period_s, callback, order)
            self._owned[node].append(timer.cancel)
            return timer
        return _RclTimer(node, period_s, callback)

    def release(self, node):
        """Cancel the loop timers and remove the intra-process subscribers ``node`` made here.

        What rclpy owns (publishers, subscriptions, rcl timers) the node
        destroys itself (:class:`ManagedGraphNode`).
        """
        for undo in self._owned.pop(node, ()):
            undo()


def _nothing():
    """``take()`` of a dispatched subscription."""


class PolledSubscription:
    """A raw subscription taken from on the loop's thread, not dispatched by the executor.

    Made by :meth:`ProcessContext.polled_subscription`: an rclpy subscription
    taken out of its node's list (the one the executors read: rclpy 7's
    ``Node._subscriptions``) as soon as it is made, before the process's
    executor spins (its QoS event handlers stay). :meth:`destroy` (at
    ``ProcessContext.release``, which ``GraphNode.destroy_node`` calls before
    rclpy destroys the node) destroys it.

    Attributes
    ----------
    topic_name : str
    dispatched : int
        Messages the executor dispatched to it nonetheless (not taken; 0).
    """

    def __init__(self, node, subscription):
        self.topic_name = subscription.topic_name
        self.dispatched = 0
        self._node = node
        self._sub = subscription
        node._subscriptions.remove(subscription)

    def take(self):
        """Take every message waiting: a list of ``(bytes, reception time [ns])``.

        The reception time is the middleware's (``received_timestamp``, on the
        system clock), or the system clock's now where the middleware gives none.
        Once destroyed, nothing.
        """
        got = []
        if self._sub is None:
            return got  # destroyed
        handle, msg_type = self._sub.handle, self._sub.msg_type
        with handle:
            taken = handle.take_message(msg_type, True)
            while taken is not None:
                data, info = taken
                got.append((data, info.get('received_timestamp') or time.time_ns()))
                taken = handle.take_message(msg_type, True)
        return got

    @property
    def destroyed(self):
        """bool: Whether :meth:`destroy` ran."""
        return self._sub is None

    def destroy(self):
        """Destroy the subscription (idempotent)."""
        sub, self._sub = self._sub, None
        if sub is not None:
            # Its QoS event handlers (incompatible QoS, type) stay the node's
            # waitables while it lives, so their warnings are logged as for any.
            for handler in sub.event_handlers:
                if handler in self._node.waitables:
                    self._node.remove_waitable(handler)
            sub.destroy()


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

    def destroy_node(self):
        """Release what the process context made for the node, then destroy it.

        A :class:`PolledSubscription` is not in rclpy's list of the node's
        subscriptions, so ``Node.destroy_node`` does not destroy it first; left
        to the garbage collector it could be finalized after its node and
        context (the likely cause of one heap corruption at the end of a
        container process, docs/results.md, "The test suite").
        """
        self.process_context.release(self)
        super().destroy_node()


class ManagedGraphNode(GraphNode, LifecycleNode):
    """A :class:`GraphNode` that is a ROS 2 managed (lifecycle) node.

    Parameters are declared and validated at construction, as for every
    node of the graph; :meth:`configure_graph` (the subclass's) creates the
    publishers, subscriptions, timers and the timing mode's driver, and every
    one of them is released at cleanup, at shutdown and after an error
    (what rclpy owns is destroyed, the process context's loop timers and
    intra-process subscribers are released). :attr:`active` is what the node
    checks before it acts on its inputs; :meth:`activate_graph` and
    :meth:`deactivate_graph` (the subclass's) start and stop it. The
    publishers are plain ones (rclpy's ``create_publisher`` of a
    ``LifecycleNode``, not ``create_lifecycle_publisher``): the node decides
    what it publishes while inactive. A transition that fails for a bad value
    (:class:`~chisel_common.node_params.StartupError`, ``ParameterError``,
    ``ValueError``) logs one line and fails (the state stays); any other
    exception logs one line and goes through ``on_error`` back to
    unconfigured, everything released.

    Parameters
    ----------
    name : str
    process_context : ProcessContext, optional
    **kwargs
        As for :class:`GraphNode`.

    Attributes
    ----------
    active : bool
        The node is in the ``active`` state.
    transition_error : str or None
        The one-line reason of the last failed transition.
    """

    def __init__(self, name, process_context=None, **kwargs):
        super().__init__(name, process_context, **kwargs)
        self.active = False
        self.transition_error = None
        self._made = None
        self._log_failures = True

    @property
    def autostart(self):
        """bool: The ``autostart`` parameter (:data:`AUTOSTART`; true if not declared)."""
        if not self.has_parameter(AUTOSTART.name):
            return True
        return self.get_parameter(AUTOSTART.name).value

    # ------------------------------------------------------------ subclass hooks
    def configure_graph(self):
        """Create what the node needs to run (publishers, subscriptions, driver)."""

    def activate_graph(self):
        """Start acting on the inputs (:attr:`active` is already true)."""

    def deactivate_graph(self):
        """Stop acting on the inputs (:attr:`active` is already false)."""

    def release_graph(self):
        """Drop what :meth:`configure_graph` made (destroyed by then): the driver."""

    # ------------------------------------------------------------ driven by the process
    def start_managed(self):
        """Configure and activate (autostart, before the executor spins).

        Raises
        ------
        StartupError
            With the failed transition's one-line reason.
        """
        self._log_failures = False  # the caller prints the reason, once
        try:
            for trigger in (self.trigger_configure, self.trigger_activate):
                if trigger() != TransitionCallbackReturn.SUCCESS:
                    raise StartupError(self.transition_error
                                       or f'{self.get_name()}: {trigger.__name__} failed')
        finally:
            self._log_failures = True

    def stop_managed(self):
        """Deactivate if active, then shut down (at the end of the process)."""
        if self.active:
            self.trigger_deactivate()
        try:
            self.trigger_shutdown()
        except Exception:  # noqa: BLE001 - already finalized (RCLError)
            pass

    def destroy_node(self):
        """Destroy the node and its lifecycle state machine.

        rclpy's ``LifecycleNode`` leaves its state machine alive, and with it
        the rcl node and the process's rmw context until interpreter exit,
        where Fast DDS is torn down under the context's graph listener thread
        (now and then a segfault at the end of the process).
        """
        super().destroy_node()
        self._state_machine.destroy_when_not_in_use()

    # ------------------------------------------------------------ lifecycle callbacks
    def on_configure(self, state):
        """Create what the node needs (:meth:`configure_graph`); FAILURE releases it."""
        before = self._entities()
        result = self._transition('configure', self.configure_graph)
        after = self._entities()
        self._made = {kind: after[kind] - before[kind] for kind in after}
        if result != TransitionCallbackReturn.SUCCESS:
            self._release()
        return result

    def on_activate(self, state):
        """Start acting on the inputs (:meth:`activate_graph`)."""
        self.active = True
        result = self._transition('activate', self.activate_graph)
        if result != TransitionCallbackReturn.SUCCESS:
            self.active = False
        return result

    def on_deactivate(self, state):
        """Stop acting on the inputs (:meth:`deactivate_graph`)."""
        self.active = False
        return self._transition('deactivate', self.deactivate_graph)

    def on_cleanup(self, state):
        """Release what :meth:`configure_graph` created."""
        return self._transition('cleanup', self._release)

    def on_shutdown(self, state):
        """Stop (from active) and release everything."""
        def shut_down():
            if self.active:
                self.active = False
                self.deactivate_graph()
            self._release()
        return self._transition('shutdown', shut_down)

    def on_error(self, state):
        """Release everything: the node goes back to unconfigured."""
        self.active = False
        try:
            self._release()
        except Exception as exc:  # noqa: BLE001 - one line, then finalized
            self.get_logger().error(f'error processing: {exc!r}')
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    # ------------------------------------------------------------ helpers
    def _transition(self, name, work):
        try:
            work()
        except (StartupError, ParameterError, ValueError) as exc:
            self.transition_error = str(exc)
            result = TransitionCallbackReturn.FAILURE
        except Exception as exc:  # noqa: BLE001 - rclpy would swallow it silently
            self.transition_error = f'{self.get_name()}: {name}: {exc!r}'
            result = TransitionCallbackReturn.ERROR
        else:
            self.transition_error = None
            return TransitionCallbackReturn.SUCCESS
        if self._log_failures:
            self.get_logger().error(f'{name} failed: {self.transition_error}')
        return result

    def _entities(self):
        return {'publisher': set(self.publishers), 'subscription': set(self.subscriptions),
                'timer': set(self.timers), 'client': set(self.clients),
                'service': set(self.services)}

    def _release(self):
        """Destroy what configure made and release it from the process context."""
        self.process_context.release(self)
        made, self._made = self._made, None
        if not made:
            return
        for kind, entities in made.items():
            destroy = getattr(self, f'destroy_{kind}')
            for entity in entities:
                destroy(entity)
        self.release_graph()
