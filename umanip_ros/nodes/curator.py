"""``curator``: the ``~/resolve_conflicts`` service runs the curation pipeline on recorded bags.

A call of ``/curator/resolve_conflicts`` (std_srvs/Trigger) curates the bag or session folder
named by the ``bag_path`` parameter with the hyperparameters of the node's parameters (tau, m,
r, bandwidth, variant, ...; defaults in ``config/curator.yaml``, equal to
:class:`umanip_ros.core.curation.params.CurationParams`) through
:func:`umanip_ros.core.curation.pipeline.curate`.
Each call writes into a new folder ``<output_dir>/<bag name>_<YYYYmmdd_HHMMSS>``: the curated
bags, ``report.json``, the plots and the retrained policy; the input is only read.  The response
carries ``success`` and a JSON ``message`` with the clusters, the samples removed, the output
paths, the policy path and the durations; on failure ``success`` is false and the message is the
reason (a bad bag, a bad parameter, a path outside ``data_root``).  Parameters are read at each
call, so ``ros2 param set /curator bag_path ...`` between calls works.

Paths: ``data_root`` (default: the working directory at start-up) bounds every path;
``bag_path`` and ``output_dir`` may be relative to it, symlinks are resolved before the check, and
a path outside it is refused.  ``output_dir`` defaults to ``<data_root>/curated``.

Threads: the job runs in a worker thread; the service callback waits for it in a reentrant
callback group under a multi-threaded executor, so the node keeps answering (parameters, a
second call) and logs the job's progress.  A call while a job runs gets ``success=false`` and a
message starting with ``busy`` at once.
"""

import json
import os
from pathlib import Path
import sys
import threading
import time
import traceback

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from std_srvs.srv import Trigger

from umanip_ros.core.curation.params import CurationParams, DEFAULTS, DESCRIPTIONS
from umanip_ros.core.errors import ConfigError, UmanipError
from umanip_ros.core.files import inside_root
from umanip_ros.core.curation import report
from umanip_ros.core.curation.pipeline import curate
from umanip_ros.nodes.executor import MultiThreadedExecutor
from umanip_ros.nodes.run import run_node

NODE_NAME = 'curator'
DEFAULT_OUTPUT = 'curated'

PATH_PARAMETERS = {
    'bag_path': 'bag or session folder to curate (relative: to data_root)',
    'output_dir': 'parent of the output folders (relative: to data_root); empty: '
                  '<data_root>/curated',
    'data_root': 'every path must lie inside this folder; empty: the working directory',
}


class Curator(Node):
    """The ``curator`` node; ``kwargs`` go to :class:`rclpy.node.Node` (context, ...)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        for name, description in PATH_PARAMETERS.items():
            self.declare_parameter(name, '', ParameterDescriptor(
                description=description, read_only=name == 'data_root'))
        for name, default in DEFAULTS.to_dict().items():
            self.declare_parameter(name, default, ParameterDescriptor(
                description=DESCRIPTIONS[name]))
        root = self.get_parameter('data_root').value or os.getcwd()
        self.data_root = Path(os.path.expanduser(root)).resolve()
        if not self.data_root.is_dir():
            raise ConfigError(f"parameter 'data_root': {self.data_root} is not a folder")
        self._params()  # bad hyperparameters stop the node at start
        self._lock = threading.Lock()
        self._job = None
        self.create_service(Trigger, '~/resolve_conflicts', self._on_resolve_conflicts,
                            callback_group=ReentrantCallbackGroup())
        self.get_logger().info(f'ready: ~/resolve_conflicts curates bag_path inside '
                               f'{self.data_root}')

    @property
    def busy(self):
        """The bag being curated, or None."""
        return self._job

    # -- parameters and paths -----------------------------------------------------------------

    def _params(self):
        names = CurationParams().to_dict()
        values = {name: self.get_parameter(name).value for name in names}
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
        stamp = time.strftime('%Y%m%d_%H%M%S')
        out = base / f'{bag.name}_{stamp}'
        k = 2
        while out.exists():
            out = base / f'{bag.name}_{stamp}_{k}'
            k += 1
        return bag, out

    # -- the service ----------------------------------------------------------------------------

    def _on_resolve_conflicts(self, _request, response):
        with self._lock:
            if self._job is not None:
                response.success = False
                response.message = f'busy: curating {self._job}; try again when it is done'
                return response
            try:
                bag, out = self._job_paths()
                params = self._params()
            except UmanipError as err:
                return self._fail(response, str(err))
            self._job = bag
        try:
            result = {}
            worker = threading.Thread(target=self._run, args=(bag, out, params, result),
                                      name='curation', daemon=True)
            worker.start()
            worker.join()
        finally:
            with self._lock:
                self._job = None
        if 'error' in result:
            return self._fail(response, result['error'])
        response.success = True
        response.message = json.dumps(result['summary'])
        self.get_logger().info(f'curated {bag} into {out}')
        return response

    def _run(self, bag, out, params, result):
        logger = self.get_logger()
        logger.info(f'curating {bag} into {out} (tau {params.tau:g}, m {params.m:g}, '
                    f'r {params.r:g}, bandwidth {params.bandwidth:g}, {params.variant})')

        def progress(label, step, steps, loss, eta_s):
            logger.info(f'{label}: step {step}/{steps}, loss {loss:.4f}, {eta_s:.0f} s left')

        try:
            summary = curate([bag], out, params, progress=progress, log=logger.info)
            result['summary'] = report.reply_summary(summary, bag, out)
        except UmanipError as err:
            result['error'] = str(err)
        except Exception as err:
            # A bug in one job must not take the node down: answer with it, log it, go on.
            logger.error(f'curation of {bag} failed unexpectedly:\n{traceback.format_exc()}')
            result['error'] = f'internal error: {err!r}'

    def _fail(self, response, reason):
        response.success = False
        response.message = reason
        self.get_logger().warning(f'~/resolve_conflicts: {reason}')
        return response


def _spin_threads(node):
    # One thread waits in the service for a job; the others answer meanwhile.
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    try:
        executor.spin()
    finally:
        executor.shutdown()


def main(args=None):
    return run_node(Curator, NODE_NAME, args, spin=_spin_threads)


if __name__ == '__main__':
    sys.exit(main())
