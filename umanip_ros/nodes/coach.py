"""``coach``: after every demonstration, what the session's data now say, for the teacher.

The node follows the session folder ``session_dir`` that the relay records into
(``<output_dir>/<session>``): every complete bag that appears there counts, whoever wrote it,
and one that goes (a discarded demonstration) no longer does.  After each change the
:class:`umanip_ros.core.curation.coach.CoachLoop` runs the curator's detection on all
demonstrations so far (warm-started, then confirmed from scratch) in a worker thread of lowered
priority, and the node publishes what it found: ``~/status`` (std_msgs/String, JSON of
:meth:`~umanip_ros.core.curation.feedback.Feedback.to_dict`: the conflicts with their choices,
votes, kept choice, verdict and the demonstrations that would lose a branch, or "no conflict";
the coverage hints; the bags skipped as unreadable) and ``~/markers``
(visualization_msgs/MarkerArray in the pose frame, for RViz), both latched; the log gets the
one-line summary and a line per conflict and hint, and ``<session_dir>/coach/`` a picture per
update.  The curation parameters are the curator's (``config/curator.yaml``), so that the
coach's last report is the curator's decision.  The coach only reads bags.  Details:
``docs/nodes_io.md``.
"""

import json
import sys

from rclpy.node import Node
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from umanip_ros.core.curation.coach import (
    Coach as CoachCore, CoachLoop, CoachParams, DESCRIPTIONS as COACH_DESCRIPTIONS, DETECTION)
from umanip_ros.core.curation.markers import marker_specs
from umanip_ros.core.curation.params import CurationParams, DEFAULTS, DESCRIPTIONS
from umanip_ros.core.errors import ConfigError
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.nodes.markers import marker_array
from umanip_ros.nodes.qos import LATCHED
from umanip_ros.nodes.run import core_logger, declare_parameters, run_node

NODE_NAME = 'coach'
PARAMETERS = {
    'session_dir': ('', 'the folder the relay records into, <output_dir>/<session>; required'),
    'scenario': ('', 'scenario (name or YAML file) drawn under the pictures; empty: none'),
    **{name: (value, COACH_DESCRIPTIONS[name]) for name, value in CoachParams().to_dict().items()},
    **{name: (DEFAULTS.to_dict()[name], DESCRIPTIONS[name]) for name in DETECTION},
}


class Coach(Node):
    """The ``coach`` node; ``kwargs`` go to :class:`rclpy.node.Node` (context, ...)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        p = declare_parameters(self, PARAMETERS)
        if not p['session_dir']:
            raise ConfigError("parameter 'session_dir' is empty; expected the folder the relay "
                              'records into, <output_dir>/<session>')
        params = CurationParams.from_dict({name: list(p[name]) if name.endswith('_names')
                                           else p[name] for name in DETECTION})
        coach = CoachParams(**{name: p[name] for name in COACH_DESCRIPTIONS})
        scenario = load_scenario(p['scenario']) if p['scenario'] else None
        self._status = self.create_publisher(String, '~/status', LATCHED)
        self._markers = self.create_publisher(MarkerArray, '~/markers', LATCHED)
        self._loop = CoachLoop(p['session_dir'], CoachCore(params, coach, scenario),
                               self._publish, core_logger(self))
        self.get_logger().info(f'coaching {self._loop.watcher.session_dir}: an update after '
                               f'every bag that appears there (tau {params.tau:g}, m '
                               f'{params.m:g}, {params.variant})')
        self._loop.start()

    @property
    def session_dir(self):
        return self._loop.watcher.session_dir

    def _publish(self, feedback):
        # From the coach's worker thread: rclpy publishers are safe to use from any thread.
        self._status.publish(String(data=json.dumps(feedback.to_dict())))
        self._markers.publish(marker_array(marker_specs(feedback),
                                           self.get_clock().now().to_msg()))

    def destroy_node(self):
        """Stop the worker (a confirming fit stops early) before the node goes."""
        self._loop.stop()
        super().destroy_node()


def main(args=None):
    return run_node(Coach, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
