"""GraphClient.call over real DDS, against a server whose first answer is lost."""

import threading
import time

import pytest
from skin_reflex.clients.graph_client import GraphClient, RESEND_S
from std_srvs.srv import SetBool, Trigger


class LosingServer:
    """
    A service that takes its first request and never answers it, then answers each.

    What a client sees when the server's answer goes out before the server has matched the
    client's reader of answers ("failed to send response (timeout)", seen under load).
    """

    def __init__(self, client, srv_type, name):
        self.srv_type = srv_type
        self.service = client.node.create_service(srv_type, name, lambda *_: None)
        self.requests = 0
        self.running = True
        self.thread = threading.Thread(target=self.serve, daemon=True)
        self.thread.start()

    def serve(self):
        handle = self.service.handle
        while self.running:
            with handle:
                taken = handle.service_take_request(self.srv_type.Request)
            if taken is None or taken[0] is None:
                time.sleep(0.01)
                continue
            self.requests += 1
            if self.requests > 1:
                response = self.srv_type.Response(success=True, message='answered')
                with handle:
                    handle.service_send_response(response, taken[1].request_id)

    def close(self):
        self.running = False
        self.thread.join()


@pytest.fixture(scope='module')
def pair(domain_id):
    server, client = (GraphClient(name, env_domain_id=domain_id)
                      for name in ('losing_server', 'caller'))
    yield server, client
    client.close()
    server.close()


def test_a_request_that_sets_a_state_is_sent_again_when_its_answer_is_lost(pair):
    server, client = pair
    losing = LosingServer(server, SetBool, '/losing/set')
    try:
        answer = client.call(SetBool, '/losing/set', SetBool.Request(data=True),
                             timeout_s=RESEND_S + 15.0)
    finally:
        losing.close()
    assert answer.success and answer.message == 'answered'
    assert losing.requests == 2


def test_an_action_is_not_sent_again(pair):
    """A Trigger (explore, save) done twice is not done once: the caller hears nothing."""
    server, client = pair
    losing = LosingServer(server, Trigger, '/losing/act')
    try:
        with pytest.raises(TimeoutError, match='waiting for the answer of /losing/act'):
            client.call(Trigger, '/losing/act', timeout_s=RESEND_S + 1.0)
    finally:
        losing.close()
    assert losing.requests == 1
