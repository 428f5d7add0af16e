"""
Inputs whose sender matters, taken with the node that published each message.

A unit list or a tile is how one node tells another what the reflex is: a unit list from
anyone re-maps it, and a negated copy of the active tile from anyone turns it around.
rclpy's take gives no publisher, so ``SourcedInputs`` takes these messages itself, each
with its publisher's gid (``PolledSubscription.take_sourced``), names the publisher from
the graph (``get_publishers_info_by_topic``: node, namespace and gid of each endpoint)
and hands the message on only when the topic's rule accepts that node
(``from_node``, ``from_publisher_of``); otherwise it is refused with a line naming the
publisher and why. A message whose publisher the graph does not name yet (its node's
discovery comes a moment after its endpoint's) waits for it up to ``PENDING_S``, and up
to ``UNNAMED_S`` while the graph has the endpoint but not its node yet (a busy machine:
a latched tile refused too early would leave the mixer without a map). Every
``AUDIT_PERIOD_S`` the graph is looked at for publishers a rule refuses: each is named
in an error once, whether it has sent anything or not.

One thread of the node's own waits on all of these subscriptions (a polled helper node,
``_<node>_<role>``, as ``skin_reflex.ros.polling``), so the handlers run in that thread.
This keeps to its own graph what a stray publisher sends; identity on a shared graph,
against a node that takes another's name, is DDS-Security's job (SROS2 enclaves).
"""

from dataclasses import dataclass
import threading
import time
import traceback

from skin_reflex.core.counted_log import CountedWarnings
from skin_reflex.ros.messages import deserialize
from skin_reflex.ros.polling import PolledReader, wait_any

WAIT_S = 0.1            # the thread looks at its pending messages and at shutdown this often
PENDING_S = 5.0         # a message whose publisher the graph does not name is kept this long
UNNAMED_S = 30.0        # ... or this long while the graph has its endpoint, still unnamed
AUDIT_PERIOD_S = 2.0    # the graph is looked at for refused publishers this often
MAX_PENDING = 100       # a topic's messages kept waiting at the most (a flood: the oldest go)
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'   # what the graph says before a node's discovery


@dataclass(frozen=True)
class Publisher:
    """A publisher of a topic as the graph names it."""

    name: str
    namespace: str

    @property
    def node(self):
        """Return the publisher's node, fully qualified: ``/ns/name``."""
        return join_name(self.namespace, self.name)


def join_name(namespace, name):
    """Return the fully qualified name of a node: ``/name`` or ``/ns/name``."""
    return namespace.rstrip('/') + '/' + name


def resolve_node(owner, name):
    """Return a node name as fully qualified, relative ones in owner's namespace."""
    return name if name.startswith('/') else join_name(owner.get_namespace(), name)


def publishers(node, topic):
    """Return {gid: Publisher} of a topic's publishers the graph names."""
    return {bytes(info.endpoint_gid): Publisher(info.node_name, info.node_namespace)
            for info in node.get_publishers_info_by_topic(topic)
            if info.node_name != UNKNOWN_NODE}


def unnamed_endpoint(node, topic, gid):
    """Return True when the graph has a publisher of gid on topic whose node it cannot name."""
    return any(bytes(info.endpoint_gid) == gid and info.node_name == UNKNOWN_NODE
               for info in node.get_publishers_info_by_topic(topic))


def from_node(fqn):
    """Return a rule: only the node ``fqn`` may publish."""
    def accept(publisher, node):
        if publisher.node != fqn:
            return f'only {fqn} sends these'
        return None
    return accept


def from_publisher_of(topic, what):
    """
    Return a rule: only a node that also publishes ``topic`` (its ``what``) may publish.

    The graph may name a node's other publishers a moment after this one: a message
    this rule refuses is looked at again, up to PENDING_S, before it is refused.
    """
    def accept(publisher, node):
        resolved = node.resolve_topic_name(topic)
        if publisher in publishers(node, resolved).values():
            return None
        return f'it publishes no {what} ({resolved}): only the node that sends them sends these'
    accept.settles = True
    return accept


@dataclass
class _Input:
    subscription: object
    msg_type: type
    topic: str            # as the graph names it
    callback: object
    accept: object
    what: str
    with_publisher: bool
    known: dict           # gid -> Publisher, the graph's answer last time
    pending: list         # (raw, gid, since) of messages the graph cannot judge yet


class SourcedInputs:
    """Low-rate subscriptions whose messages are handed on only from accepted publishers."""

    def __init__(self, owner, role='inputs'):
        self.owner = owner
        self.reader = PolledReader(owner, role)
        self.inputs = []
        self.reported = set()     # (topic, gid) of publishers named in an error
        self.suspects = {}        # (topic, gid) -> when a rule that settles first refused it
        self.refusals = CountedWarnings(owner.get_logger(), period_s=10.0)
        self.thread = None
        self.running = False
        self.audit_s = -float('inf')

    def subscribe(self, msg_type, topic, qos, callback, accept, what, with_publisher=False):
        """
        Subscribe to a topic: callback(msg) gets each message a publisher sent that accept takes.

        ``accept(publisher, node)`` returns None for a publisher whose messages count, else
        why not; ``what`` names the messages in log lines (``a unit list``). With
        ``with_publisher`` the callback is given the Publisher too.
        """
        subscription = self.reader.subscribe(msg_type, topic, qos, raw=True)
        resolved = subscription.subscription.topic_name
        self.inputs.append(_Input(subscription, msg_type, resolved, callback, accept, what,
                                  with_publisher, {}, []))

    def start(self):
        """Start the thread that takes and hands on the messages."""
        self.running = True
        self.thread = threading.Thread(target=self._loop, daemon=True,
                                       name=f'{self.owner.get_name()}_inputs')
        self.thread.start()

    def close(self):
        self.running = False
        if self.thread is not None and self.thread is not threading.current_thread():
            self.thread.join(timeout=2.0)
        self.reader.close()

    # --- the thread -----------------------------------------------------------------------

    def _loop(self):
        context = self.reader.node.context
        subscriptions = [i.subscription for i in self.inputs]
        while self.running:
            try:
                wait_any(subscriptions, WAIT_S, context)
                for entry in self.inputs:
                    taken = entry.subscription.take_sourced()
                    while taken is not None:
                        entry.pending.append((*taken, time.monotonic()))
                        if len(entry.pending) > MAX_PENDING:
                            entry.pending.pop(0)
                            self.refusals(f'{entry.what} on {entry.topic} dropped: more than '
                                          f'{MAX_PENDING} wait for the graph to name their '
                                          'publisher')
                        taken = entry.subscription.take_sourced()
                    self._hand_on(entry)
                if time.monotonic() - self.audit_s >= AUDIT_PERIOD_S:
                    self.audit_s = time.monotonic()
                    self.audit()
            except Exception:  # noqa: B902  a bad message must not end the inputs
                if not (self.running and context.ok()):
                    return     # the context went away while shutting down
                self.owner.get_logger().error(f'input failed:\n{traceback.format_exc()}',
                                              throttle_duration_sec=5.0)
                time.sleep(WAIT_S)

    def _publisher(self, entry, gid):
        publisher = entry.known.get(gid)
        if publisher is None:
            entry.known = publishers(self.reader.node, entry.topic)
            publisher = entry.known.get(gid)
        return publisher

    def _hand_on(self, entry):
        """Hand on an input's messages in order; those the graph cannot judge yet wait."""
        while entry.pending:
            raw, gid, since = entry.pending[0]
            waited = time.monotonic() - since >= PENDING_S
            publisher = self._publisher(entry, gid)
            if publisher is None:
                if not waited or (time.monotonic() - since < UNNAMED_S and unnamed_endpoint(
                        self.reader.node, entry.topic, gid)):
                    return
                entry.pending.pop(0)
                self.refusals(f'{entry.what} on {entry.topic} refused: its publisher is not '
                              'in the graph (gone before it was discovered?)')
                continue
            reason = entry.accept(publisher, self.reader.node)
            if reason is not None and getattr(entry.accept, 'settles', False) and not waited:
                return
            entry.pending.pop(0)
            if reason is not None:
                self.refusals(f'{entry.what} from {publisher.node} on {entry.topic} refused: '
                              f'{reason}')
                continue
            try:
                msg = deserialize(raw, entry.msg_type)
            except ValueError as err:
                self.refusals(f'{entry.what} from {publisher.node} ignored: {err}')
                continue
            if entry.with_publisher:
                entry.callback(msg, publisher)
            else:
                entry.callback(msg)

    def audit(self):
        """Name, once each, the publishers of these topics that a rule refuses."""
        now = time.monotonic()
        for entry in self.inputs:
            entry.known = publishers(self.reader.node, entry.topic)
            for gid, publisher in entry.known.items():
                key = (entry.topic, gid)
                if key in self.reported:
                    continue
                reason = entry.accept(publisher, self.reader.node)
                if reason is None:
                    self.suspects.pop(key, None)
                    continue
                if getattr(entry.accept, 'settles', False) and \
                        now - self.suspects.setdefault(key, now) < PENDING_S:
                    continue     # the graph may not have named its other publishers yet
                self.reported.add(key)
                self.owner.get_logger().error(
                    f'another publisher on {entry.topic}: {publisher.node} ({reason}): '
                    f'{entry.what} from it is refused')
