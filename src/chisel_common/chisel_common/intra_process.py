"""Delivery of the graph's signal topics between the nodes of one process, past DDS."""

import collections

from chisel_common import topics

__all__ = ['IntraProcess', 'IntraProcessPublisher', 'ServedSubscription']

#: The timing modes whose nodes are served (every graph mode).
SERVED_MODES = ('realtime', 'lockstep')


class IntraProcess:
    """Delivery of the graph's signal topics between the nodes of one process, past DDS.

    rclpy has no intra-process communication, and a link between two nodes of
    one process over DDS is a Fast DDS intra-process delivery: inside
    ``publish`` the reliable writer hands the sample to each local reader, and
    the executor then calls the reader's callback through its event queue;
    twelve of those a cycle cost the container's thread about a third of its
    time (docs/graph.md, "Intra-process delivery"; docs/results.md, "The
    realtime settings in chisel_common"). Here, as
    rclcpp's intra-process manager does, a publisher of this process posts the
    serialized message to the process's subscribers of its topic, and the
    :class:`~chisel_common.loop.ControlLoop` calls them in order on the
    executor's thread: the same bytes, the same callbacks, no copy through DDS.
    A *background* subscriber (the recorder, the live view: they publish
    nothing the cycle waits for) is called once the cycle's own callbacks are
    done, in the order its messages were posted: the recorder's calls (four
    a cycle came before the command) then no longer sit between the sensor's
    sample and the drive's command (docs/graph.md, "Intra-process delivery").

    Scope: realtime and lock-step mode, raw (serialized) subscriptions, the
    topics in :data:`chisel_common.topics.GRAPH_TOPICS` whose publishing node
    (:data:`chisel_common.topics.PUBLISHER_NODE`) runs in this process.
    Lock-step's nodes wait for stamps, not time, so the delivery changes no
    value (the lock-step graph equals the simulator as before); its ring's
    one DDS hop is then the drive's ``/clock``. A served subscriber has no
    DDS reader, so DDS readers elsewhere (a recorder process, a test,
    ``ros2 topic echo``) still get every message, and the publisher skips DDS when it has none; a
    subscriber that guards its topic against intruders
    (:class:`~chisel_common.guards.PublisherGuard`) keeps a DDS reader that
    only counts the topic's publishers (best effort, depth 1; every message on
    it is either this process's own copy or an intruder's, neither used). The
    publisher does not count those readers as DDS readers to send to: their
    copy would cost a Fast DDS delivery in ``publish`` and an executor wake-up
    for a callback that drops it (two a cycle, the command's and the
    wrench's; docs/results.md, "Observers last, fewer clocks, 2026-12-25 morning").
    :class:`~chisel_common.graph_endpoints.GraphBarrier` counts the served
    subscribers that have no DDS reader as present.

    Parameters
    ----------
    local_nodes : iterable of str
        Names of the nodes this process runs (``'force_sensor'``, ...).
    """

    def __init__(self, local_nodes):
        local = {f'/chisel/{n}' for n in local_nodes}
        self.topics = frozenset(t for t in topics.GRAPH_TOPICS
                                if topics.PUBLISHER_NODE[t] in local)
        #: Per topic: (callback, the queue its calls wait in).
        self._subscribers = {t: [] for t in self.topics}
        self._hidden = collections.Counter()
        self._guards = collections.Counter()
        self._queue = collections.deque()
        self._later = collections.deque()

    def serves(self, node, topic):
        """Return whether ``topic`` goes past DDS for ``node`` (a graph mode, published here)."""
        return topic in self.topics and getattr(node, 'mode', None) in SERVED_MODES

    def add_subscriber(self, topic, callback, hidden=True, background=False):
        """Deliver ``topic`` to ``callback(data)``; ``hidden``: it has no DDS reader.

        ``background``: called after the queue of the other subscribers is empty.
        """
        self._subscribers[topic].append((callback, self._later if background else self._queue))
        if hidden:
            self._hidden[topic] += 1
        else:
            self._guards[topic] += 1

    def remove_subscriber(self, topic, callback, hidden=True):
        """Stop delivering ``topic`` to ``callback`` (its node is cleaned up); drop its queue."""
        subscribers = self._subscribers[topic]
        subscribers.remove(next(s for s in subscribers if s[0] is callback))
        if hidden:
            self._hidden[topic] -= 1
        else:
            self._guards[topic] -= 1
        for queue in (self._queue, self._later):
            kept = [item for item in queue if item[0] is not callback]
            queue.clear()
            queue.extend(kept)

    def hidden_subscribers(self, topic):
        """Return how many served subscribers of ``topic`` DDS does not see."""
        return self._hidden[topic]

    def guard_readers(self, topic):
        """Return how many served subscribers of ``topic`` keep a DDS reader (a guard's)."""
        return self._guards[topic]

    def post(self, topic, data):
        """Queue ``data`` for every subscriber of ``topic`` in this process."""
        for callback, queue in self._subscribers[topic]:
            queue.append((callback, data))

    def drain(self):
        """Call the queued subscribers in order (and what they publish); return how many.

        The background subscribers' calls, in their order, whenever the others' queue is empty.
        """
        queue, later = self._queue, self._later
        n = 0
        while queue or later:
            callback, data = (queue or later).popleft()
            callback(data)
            n += 1
        return n


class IntraProcessPublisher:
    """A publisher of a served topic: posts to this process's subscribers, DDS for the rest.

    Has what the nodes and :class:`~chisel_common.graph_endpoints.GraphBarrier` use of an
    rclpy publisher:
    ``publish(data)``, ``topic_name``, ``get_subscription_count()`` and
    ``handle`` (the DDS publisher's).
    """

    def __init__(self, publisher, intra):
        self._pub = publisher
        self._intra = intra
        self.topic_name = publisher.topic_name
        self.handle = publisher.handle

    def publish(self, data):
        """Post the serialized ``data`` here; publish it to DDS if DDS has other readers.

        Other than this process's guard readers, which only count publishers.
        """
        intra = self._intra
        intra.post(self.topic_name, data)
        if self._pub.get_subscription_count() > intra.guard_readers(self.topic_name):
            self._pub.publish(data)

    def get_subscription_count(self):
        """DDS readers matched, plus this process's served subscribers without one."""
        return self._pub.get_subscription_count() + \
            self._intra.hidden_subscribers(self.topic_name)


class ServedSubscription:
    """What a served subscriber without a DDS reader returns: its topic name."""

    def __init__(self, topic):
        self.topic_name = topic
