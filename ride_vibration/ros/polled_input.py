"""
The node's polled inputs: subscriptions it drains at each tick, outside the executor.

Inputs are taken at the tick instead of one executor wake-up per message (each wake-up of the
Python executor costs more than the model step).
"""

from __future__ import annotations

from rclpy.callback_groups import CallbackGroup
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node


class PolledCallbackGroup(CallbackGroup):
    """A callback group the executor never waits on: the node takes its messages itself."""

    def can_execute(self, entity) -> bool:
        """Never: keeps the entity out of the executor's wait set."""
        return False

    def beginning_execution(self, entity) -> bool:
        """Never: the executor must not run these callbacks."""
        return False

    def ending_execution(self, entity) -> None:
        """Do nothing."""


class PolledInput:
    """
    A subscription the node drains at each tick, at most ``limit`` messages a tick.

    Inputs are taken at the tick instead of one executor wake-up per message (each wake-up of
    the Python executor costs more than the model step). What the middleware's history
    overwrote because more came than the node takes (a flood) shows as a gap in the
    publisher's sequence numbers: :meth:`take` returns it as ``lost`` when the topic has one
    publisher (with several, their numbers interleave and the loss is not known).
    """

    def __init__(self, node: Node, msg_type: type, topic: str, qos, limit: int,
                 raw: bool = False) -> None:
        """Subscribe ``topic`` (relative name) outside the executor's wait set."""
        self.sub = node.create_subscription(
            msg_type, topic, _ignore, qos, raw=raw, callback_group=PolledCallbackGroup(),
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self.limit = limit
        self._last_seq: int | None = None

    def take(self, limit: int | None = None) -> tuple[list, int]:
        """Return (messages taken, messages lost before them)."""
        sub, taken, gap = self.sub, [], 0
        last = self._last_seq
        try:
            with sub.handle:
                for _ in range(self.limit if limit is None else limit):
                    result = sub.handle.take_message(sub.msg_type, sub.raw)
                    if result is None:
                        break
                    msg, info = result
                    seq = info.get('publication_sequence_number')
                    if seq is not None:
                        if last is not None and seq > last + 1:
                            gap += seq - last - 1
                        last = seq
                    taken.append(msg)
        except InvalidHandle:  # shutting down
            return [], 0
        self._last_seq = last
        if gap and sub.get_publisher_count() != 1:
            gap = 0
        return taken, gap


def _ignore(msg: object) -> None:
    """Do nothing: a polled subscription's callback is never called."""
