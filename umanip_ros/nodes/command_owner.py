"""One source drives the arm at a time: taking ``/lbr/command/twist`` from the relay and back.

The teleop relay is the arm's default source; it publishes all the time.  Another source (the
policy node while enabled, the replay while it plays commands) first sets the relay's
``command_owner`` parameter to its own node name: the relay sends one zero and falls silent, and
only then, once the relay has answered, does the source publish.  Done, the source sets it back
to ``''`` after its last command.  The relay refuses a second source while one holds the topic
(:func:`umanip_ros.core.teleop.relay.check_owner`), so two can never drive the arm at once.
Without a relay to ask (``relay_node`` empty, or no relay there) the source drives alone.
"""

import threading
import time

from rcl_interfaces.srv import SetParameters
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.parameter import Parameter

from umanip_ros.nodes.executor import NextRound, until_done

#: s to wait for the relay's answer, and at start-up for the relay to be discovered.
CLAIM_TIMEOUT_S = 5.0
#: The relay's parameter that names the source driving the arm.
OWNER_PARAMETER = 'command_owner'


class CommandClaim:
    """Takes the command topic from the relay ``relay_node`` for ``node`` and gives it back."""

    def __init__(self, node, relay_node):
        self._node = node
        self.name = node.get_fully_qualified_name()
        self.relay_node = relay_node
        # A group of its own: the answer must get through while the coroutine that waits for
        # it holds the node's default group (a service callback, a timer).
        self._client = (node.create_client(SetParameters, f'{relay_node}/set_parameters',
                                           callback_group=MutuallyExclusiveCallbackGroup())
                        if relay_node else None)

    def _request(self, take):
        """The rclpy future of the relay's answer, or None when there is no relay to ask."""
        if self._client is None or not self._client.service_is_ready():
            return None
        value = self.name if take else ''
        return self._client.call_async(SetParameters.Request(parameters=[
            Parameter(OWNER_PARAMETER, Parameter.Type.STRING, value).to_parameter_msg()]))

    def _outcome(self, future, take):
        what = 'take the arm from' if take else 'give the arm back to'
        if future is None:
            return True, f'no relay at {self.relay_node or "(none)"} to {what}'
        if not future.done() or future.result() is None:
            return False, f'{self.relay_node} did not answer within {CLAIM_TIMEOUT_S:g} s'
        result = future.result().results[0]
        if not result.successful:
            return False, f'{self.relay_node} refused: {result.reason}'
        return True, f'{"took the arm from" if take else "gave the arm back to"} {self.relay_node}'

    async def switch(self, take, wait_for_relay=False):
        """Take (``take``) or give back the arm, in a coroutine callback; ``(ok, message)``.

        ``wait_for_relay``: give a relay that is not discovered yet (start-up) the timeout.
        """
        deadline = time.monotonic() + CLAIM_TIMEOUT_S
        while wait_for_relay and self._client is not None and \
                not self._client.service_is_ready() and time.monotonic() < deadline:
            await NextRound()
        future = self._request(take)
        await until_done(future, CLAIM_TIMEOUT_S, self._node.executor.wake)
        return self._outcome(future, take)

    def switch_blocking(self, take, wait_for_relay=False):
        """:meth:`switch` for a thread of its own while the executor spins elsewhere."""
        deadline = time.monotonic() + CLAIM_TIMEOUT_S
        while wait_for_relay and self._client is not None and \
                not self._client.service_is_ready() and time.monotonic() < deadline:
            time.sleep(0.05)
        future = self._request(take)
        if future is not None:
            answered = threading.Event()
            future.add_done_callback(lambda _: answered.set())
            answered.wait(CLAIM_TIMEOUT_S)
        return self._outcome(future, take)
