"""Warnings about bad messages, at most one a period however fast the messages come."""

import time


class WarnThrottle:
    """``throttle(message)``: ``logger.warning(message)`` at most once every ``period_s``.

    For warnings about messages that may come at their topic's rate (a bad input at 1 kHz):
    rclpy's own ``throttle_duration_sec`` costs about half a millisecond of CPU per call even
    when it stays silent, which at 1 kHz is half a core.  This decides on the monotonic clock
    first.  Returns whether it logged.
    """

    def __init__(self, logger, period_s):
        self._logger, self._period_ns, self._next_ns = logger, int(period_s * 1e9), 0

    def __call__(self, message):
        now = time.monotonic_ns()
        if now < self._next_ns:
            return False
        self._next_ns = now + self._period_ns
        self._logger.warning(message)
        return True
