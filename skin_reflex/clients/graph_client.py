"""
A client of the running graph, as ros2 topic echo, service call and param set are.

It has its own Context and executor, so that tests and the demo
talk to the real nodes over DDS.
"""

import contextlib
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python

# a request that sets or reads a state, without an answer this long, is sent again
# (GraphClient.call)
RESEND_S = 5.0
# the service types whose requests do so, (package, type): the same request twice leaves
# the node as once. An action (a Trigger: explore, save) is sent once
IDEMPOTENT = {('std_srvs', 'SetBool')} | {
    ('rcl_interfaces', name) for name in ('SetParameters', 'GetParameters', 'ListParameters',
                                          'DescribeParameters', 'GetParameterTypes')}


def wait_until(condition, timeout_s, spin=None, what='condition'):
    """Call spin() until condition() is true; raise TimeoutError after timeout_s."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return
        if spin is not None:
            spin()
        else:
            time.sleep(0.01)
    if condition():
        return
    raise TimeoutError(f'timed out after {timeout_s:g} s waiting for {what}')


class GraphClient:
    """One rclpy node in its own context, with helpers that wait by condition."""

    def __init__(self, name='skin_reflex_client', env_domain_id=None, use_sim_time=False):
        self.context = Context()
        kwargs = {} if env_domain_id is None else {'domain_id': int(env_domain_id)}
        rclpy.init(context=self.context, **kwargs)
        self.node = Node(name, context=self.context,
                         parameter_overrides=[Parameter('use_sim_time', value=use_sim_time)])
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.latest = {}
        self.counts = {}
        self.clients = {}       # (service type, name) -> its client
        self.others = {}        # name -> a node of this client's under that name

    def named_node(self, name, namespace=None):
        """
        Return a node of this client's named ``name``, spun with it (made on first use).

        For a test that stands in for one of the system's nodes: a unit list, a tile or a
        new tile counts only from the node that sends it (``skin_reflex.ros.sources``).
        """
        key = (name, namespace)
        if key not in self.others:
            self.others[key] = Node(name, namespace=namespace, context=self.context)
            self.executor.add_node(self.others[key])
        return self.others[key]

    def spin(self, timeout_s=0.01):
        self.executor.spin_once(timeout_sec=timeout_s)

    def spin_for(self, duration_s):
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            self.spin(min(0.05, max(end - time.monotonic(), 0.0)))

    def wait(self, condition, timeout_s, what='condition'):
        wait_until(condition, timeout_s, self.spin, what)

    def subscribe(self, msg_type, topic, qos=10, on_message=None):
        """Keep the latest message of a topic and count them; on_message(msg) sees each."""
        self.counts[topic] = 0

        def callback(msg, topic=topic):
            self.latest[topic] = msg
            self.counts[topic] += 1
            if on_message is not None:
                on_message(msg)
        return self.node.create_subscription(msg_type, topic, callback, qos)

    @contextlib.contextmanager
    def subscribed(self, msg_type, topic, qos=10, on_message=None):
        """
        subscribe() for the length of a with block.

        Every message the executor hands to a callback costs tens of microseconds of
        Python: a 1 kHz topic subscribed for good keeps a core busy while the client spins.
        """
        subscription = self.subscribe(msg_type, topic, qos, on_message)
        try:
            yield subscription
        finally:
            self.node.destroy_subscription(subscription)

    def wait_for_message(self, topic, timeout_s=10.0, after=None):
        """Return the next message on a subscribed topic (after ``after`` messages)."""
        start = self.counts[topic] if after is None else after
        self.wait(lambda: self.counts[topic] > start, timeout_s, f'a message on {topic}')
        return self.latest[topic]

    def call(self, srv_type, name, request=None, timeout_s=30.0, resend_s=None):
        """
        Call a service and return its response, as ``ros2 service call`` does.

        One client a service, kept for the next calls: a new client's reader of the
        responses must first be discovered by the server, and a response the server
        sends before that is lost (a ready service that never answered: the server said
        "failed to send response (timeout): client will not receive response"). A
        request that may be made twice (``resend_s``; by default RESEND_S for the
        IDEMPOTENT types) is sent again after that long without an answer.
        """
        if resend_s is None and (srv_type.__module__.split('.')[0],
                                 srv_type.__name__) in IDEMPOTENT:
            resend_s = RESEND_S
        client = self.clients.get((srv_type, name))
        if client is None:
            client = self.clients[(srv_type, name)] = self.node.create_client(srv_type, name)
        self.wait(client.service_is_ready, min(timeout_s, 15.0), f'service {name}')
        request = request if request is not None else srv_type.Request()
        deadline = time.monotonic() + timeout_s
        while True:
            future = client.call_async(request)
            left = deadline - time.monotonic()
            with contextlib.suppress(TimeoutError):
                self.wait(future.done, max(min(left, resend_s or left), 0.0), 'an answer')
            if future.done():
                return future.result()
            client.remove_pending_request(future)
            if time.monotonic() >= deadline:
                raise TimeoutError(f'timed out after {timeout_s:g} s waiting for the answer '
                                   f'of {name}')

    def set_parameters(self, node_name, **values):
        """Set parameters of a node through its SetParameters service; return the results."""
        from rcl_interfaces.srv import SetParameters
        request = SetParameters.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        return self.call(SetParameters, f'/{node_name}/set_parameters', request).results

    def get_parameters(self, node_name, *names):
        """Return the values of a node's parameters through its GetParameters service."""
        from rcl_interfaces.srv import GetParameters
        response = self.call(GetParameters, f'/{node_name}/get_parameters',
                             GetParameters.Request(names=list(names)))
        return [parameter_value_to_python(v) for v in response.values]

    def close(self):
        self.executor.shutdown()
        for other in self.others.values():
            other.destroy_node()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
