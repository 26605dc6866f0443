"""``~/progress``: what a node's long job is doing, for a user who waits on its service.

A blocking service such as the curator's ``~/resolve_conflicts`` gives nothing back until it is
done; while it runs, :class:`ProgressTopic` publishes every stage and training report of the
job on ``~/progress`` as a JSON ``std_msgs/String``, so ``ros2 topic echo /curator/progress``
in a second terminal shows it.  Each message holds ``job`` (what runs), ``phase``, ``step``,
``steps``, ``eta_s`` (of the phase), ``loss``, ``elapsed_s`` and ``message`` (the last log line);
the phase is ``started``, then the pipeline's stages, then ``done`` or ``failed``.  The topic is
latched (transient local, depth 1): a subscriber that comes late gets the latest state.  Every
report is logged too.
"""

import json
import time

from std_msgs.msg import String

from umanip_ros.nodes.qos import LATCHED

PROGRESS_QOS = LATCHED


class ProgressTopic:
    """The ``~/progress`` publisher of ``node``; its methods are the core's callbacks."""

    def __init__(self, node):
        self._pub = node.create_publisher(String, '~/progress', PROGRESS_QOS)
        self._logger = node.get_logger()
        self._state = {}
        self._t0 = time.monotonic()

    def _publish(self, **fields):
        self._state.update(fields, elapsed_s=round(time.monotonic() - self._t0, 3))
        self._pub.publish(String(data=json.dumps(self._state)))

    def start(self, job):
        """A new job begins."""
        self._t0 = time.monotonic()
        self._state = {'job': str(job), 'step': 0, 'steps': 0, 'eta_s': None, 'loss': None,
                       'message': ''}
        self._publish(phase='started')

    def progress(self, label, step, steps, loss, eta_s):
        """``progress(label, step, steps, loss, eta_s)`` of the core's training loops."""
        self._logger.info(f'{label}: step {step}/{steps}, loss {loss:.4f}, {eta_s:.0f} s left')
        self._publish(phase=label, step=int(step), steps=int(steps), loss=float(loss),
                      eta_s=round(float(eta_s), 1))

    def log(self, line):
        """``log(line)`` of the core: one line per stage."""
        self._logger.info(line)
        self._publish(message=str(line))

    def finish(self, error=None):
        """The job ended, with ``error`` (a line) if it failed."""
        self._publish(phase='failed' if error else 'done', eta_s=0.0,
                      message=str(error) if error else self._state.get('message', ''))
