"""``curator``: the ``~/resolve_conflicts`` service runs the curation pipeline on recorded bags.

A call of ``/curator/resolve_conflicts`` (std_srvs/Trigger) curates the bag or session folder
``bag_path`` with the node's curation parameters (defaults: ``config/curator.yaml``, equal to
:class:`~umanip_ros.core.curation.params.CurationParams`) and topics (``SOURCE_TOPICS``), read at
each call, through :func:`~umanip_ros.core.curation.pipeline.curate` into a new folder
``<output_dir>/<bag name>_<YYYYmmdd_HHMMSS>``; the input is only read.  The reply is ``success``
and a JSON summary (:func:`umanip_ros.core.curation.report.reply_summary`), or the reason of the
failure.  The job runs in the service's thread of a reentrant group under a multi-threaded
executor, so the node keeps answering meanwhile; a call while a job runs gets ``busy ...`` at
once.  While it runs, ``~/progress`` tells its phase, step and ETA.  Every path, and every file
the job opens, must resolve inside ``data_root``.  Details: ``docs/nodes_io.md``.
"""

import gc
import json
import os
from pathlib import Path
import sys
import threading
import traceback

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from std_srvs.srv import Trigger

from umanip_ros.core.curation import report
from umanip_ros.core.curation.params import CurationParams, DEFAULTS, DESCRIPTIONS
from umanip_ros.core.curation.pipeline import curate
from umanip_ros.core.curation.resolver import import_libraries
from umanip_ros.core.data.schema import SOURCE_TOPICS
from umanip_ros.core.errors import ConfigError, UmanipError
from umanip_ros.core.files import inside_root, new_folder
from umanip_ros.core.robot import iiwa7
from umanip_ros.nodes.executor import MultiThreadedExecutor
from umanip_ros.nodes.progress import ProgressTopic
from umanip_ros.nodes.run import declare_parameters, run_node

NODE_NAME = 'curator'
DEFAULT_OUTPUT = 'curated'
PARAMETERS = {
    'bag_path': ('', 'bag or session folder to curate (relative: to data_root)'),
    'output_dir': ('', 'parent of the output folders (relative: to data_root); empty: '
                       '<data_root>/curated'),
    'data_root': ('', 'every path must lie inside this folder; empty: the working directory'),
    **{name: (default, f'{what} in the bags') for name, (default, what) in SOURCE_TOPICS.items()},
    **{name: (default, DESCRIPTIONS[name]) for name, default in DEFAULTS.to_dict().items()},
}


class Curator(Node):
    """The ``curator`` node; ``curate`` runs a job (a fake in tests), ``kwargs`` go to
    :class:`rclpy.node.Node` (context, ...)."""

    def __init__(self, curate=curate, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        p = declare_parameters(self, PARAMETERS, writable=set(PARAMETERS) - {'data_root'})
        self.data_root = Path(os.path.expanduser(p['data_root'] or os.getcwd())).resolve()
        if not self.data_root.is_dir():
            raise ConfigError(f"parameter 'data_root': {self.data_root} is not a folder")
        self._params()  # bad hyperparameters stop the node at start
        self._curate = curate
        import_libraries()  # now, not in the first call
        self._lock = threading.Lock()
        self._job = None
        self.progress = ProgressTopic(self)
        self.create_service(Trigger, '~/resolve_conflicts', self._on_resolve_conflicts,
                            callback_group=ReentrantCallbackGroup())
        self.get_logger().info(f'ready: ~/resolve_conflicts curates bag_path inside '
                               f'{self.data_root}')

    @property
    def curating(self):
        """The bag being curated, or None."""
        return self._job

    def _params(self):
        values = {name: self.get_parameter(name).value for name in DESCRIPTIONS}
        for name in ('state_names', 'action_names'):
            values[name] = list(values[name])
        return CurationParams.from_dict(values)

    def _job_paths(self):
        bag_path = self.get_parameter('bag_path').value
        if not bag_path:
            raise ConfigError("parameter 'bag_path' is empty; set it to a bag or a session "
                              f'folder inside {self.data_root}')
        bag = inside_root(self.data_root, bag_path, 'bag_path')
        if not bag.exists():
            raise ConfigError(f"parameter 'bag_path': {bag} does not exist")
        base = inside_root(self.data_root, self.get_parameter('output_dir').value
                           or DEFAULT_OUTPUT, 'output_dir')
        return bag, new_folder(base, bag.name)

    def _on_resolve_conflicts(self, _request, response):
        with self._lock:
            if self._job is not None:
                busy = f'busy: curating {self._job}; try again when it is done'
                return self._answer(response, None, busy)
            try:
                bag, out = self._job_paths()
                params = self._params()
            except UmanipError as err:
                return self._answer(response, None, str(err))
            self._job = bag
        self.progress.start(bag)
        try:
            summary, error = self._run(bag, out, params), None
        except UmanipError as err:
            summary, error = None, str(err)
        except Exception as err:
            # A bug in one job must not take the node down: answer with it, log it, go on.
            self.get_logger().error(f'curation of {bag} failed unexpectedly:\n'
                                    f'{traceback.format_exc()}')
            summary, error = None, f'internal error: {err!r}'
        finally:
            with self._lock:
                self._job = None
            # A job leaves reference cycles (every matplotlib figure is one, with its pixel
            # buffer); free them now, not when the collector next gets to its oldest generation.
            gc.collect()
        self.progress.finish(error)
        return self._answer(response, summary, error)

    def _run(self, bag, out, params):
        logger = self.get_logger()
        logger.info(f'curating {bag} into {out} (tau {params.tau:g}, m {params.m:g}, '
                    f'r {params.r:g}, bandwidth {params.bandwidth:g}, {params.variant})')
        source = iiwa7.bag_source(*(self.get_parameter(name).value for name in SOURCE_TOPICS))
        summary = self._curate([bag], out, params, progress=self.progress.progress,
                               log=self.progress.log, root=self.data_root, source=source)
        logger.info(f'curated {bag} into {out}')
        return report.reply_summary(summary, bag, out)

    def _answer(self, response, summary, reason):
        response.success = summary is not None
        response.message = json.dumps(summary) if response.success else reason
        if not response.success:
            self.get_logger().warning(f'~/resolve_conflicts: {reason}')
        return response


def main(args=None):
    # One thread waits in the service for a job; the others answer meanwhile.
    return run_node(Curator, NODE_NAME, args,
                    executor=lambda node: MultiThreadedExecutor(num_threads=4))


if __name__ == '__main__':
    sys.exit(main())
