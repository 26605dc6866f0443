"""``curate(jobs=2)``: the curation on two cores, split by the libraries each half imports.

On a two-core machine the imports are most of the job's critical path: torch, and
scikit-learn with scipy, each a second or two, one after the other in one process.  With two
jobs they are imported side by side:

- the **worker** (:class:`Worker`, forked before this process imports torch) reads the bags,
  imports scikit-learn and scipy, runs the :class:`~.resolver.ConflictResolver` and draws the
  figures, importing matplotlib while it waits for the networks;
- **this process** imports torch meanwhile and trains every network: the uncertainty of each
  pass, which the resolver asks for through :class:`RemoteUncertainty`, and the curated policy;
  the comparison policy trains in a third process, forked from this one once the data are read
  (:func:`.pipeline.curate`).

Each network trains from the same arrays and seeds as in one process, so the outputs are those
of ``jobs=1`` (a test compares them).  The worker never imports torch, and this process never
imports scikit-learn or matplotlib.
"""

import copy
import functools
import threading
import time

from umanip_ros.core.errors import UmanipError
from umanip_ros.core.forked import ForkedCall

# What the worker tells this process, in this order: the data it read, then per pass a network
# to fit and the uncertainty it gives, then the fitted resolver; its log lines whenever it has
# one.  This process answers each fit and uncertainty, and sends the output folder first and
# SAVED once the policies are saved.
READ, FIT, UNCERTAINTY, RESOLVED, LOG = 'read', 'fit', 'uncertainty', 'resolved', 'log'
SAVED = 'policies saved'


class Worker:
    """The worker process, as this process sees it.  Forks it, then imports torch."""

    def __init__(self, paths, params, source, root, scenario, plots, log, progress):
        self._call = ForkedCall(_work, paths, params, source, root, scenario, plots,
                                name='the curation worker')
        self._log = log
        try:
            self._networks = _Networks(progress)
        except BaseException:
            self._call.cancel()
            raise

    def read(self):
        """What :func:`bag_reader.read_session` returned in the worker."""
        kind, inputs = self._receive()
        _expect(kind, READ)
        return inputs

    def resolve(self, out):
        """Send the output folder, train the networks the resolver asks for, and return the
        fitted resolver (``network_``: its first pass's networks, from this process) and the
        seconds its fit took in the worker."""
        self._call.send(out)
        while True:
            kind, body = self._receive()
            if kind == RESOLVED:
                resolver, seconds = body
                resolver.network_ = self._networks.first
                return resolver, seconds
            self._call.send(self._networks.answer(kind, body))

    def policies_saved(self, folders):
        """Tell the worker where the policies are saved (name -> folder): it draws the vector
        fields from them."""
        self._call.send((SAVED, {name: str(path) for name, path in folders.items()}))

    def figures(self):
        """Wait for the worker: the paths of its figures and the seconds it spent on them."""
        return self._call.result()

    def cancel(self):
        self._call.cancel()

    def _receive(self):
        """The worker's next message that is not a log line; its log lines go to the log."""
        while True:
            kind, body = self._call.receive()
            if kind != LOG:
                return kind, body
            self._log(body)


def _expect(kind, wanted):
    if kind != wanted:
        raise UmanipError(f'the curation worker sent {kind!r} where {wanted!r} was due')


class _Networks:
    """The uncertainty networks the worker's resolver fits, held here by their index."""

    def __init__(self, progress):
        from umanip_ros.core.curation.uncertainty import AleatoricUncertainty
        self._make, self._progress, self._fitted = AleatoricUncertainty, progress, []

    def answer(self, kind, body):
        if kind == FIT:
            (args, kwargs), states, actions, init = body
            init = None if init is None else self._fitted[init].network_
            self._fitted.append(self._make(*args, progress=self._progress, **kwargs).fit(
                states, actions, init=init))
            return len(self._fitted) - 1
        _expect(kind, UNCERTAINTY)
        index, states = body
        return self._fitted[index].uncertainty(states)

    @property
    def first(self):
        return self._fitted[0].network_ if self._fitted else None


class RemoteUncertainty:
    """Stands in for :class:`~.uncertainty.AleatoricUncertainty` in the worker: made with its
    arguments, it has the networks fitted and evaluated by the parent process, and its
    ``network_`` is their index there (what ``fit(init=...)`` takes)."""

    def __init__(self, inbox, *args, progress=None, **kwargs):
        self._inbox, self._settings = inbox, (args, kwargs)

    def fit(self, states, actions, init=None):
        self.network_ = self._ask(FIT, (self._settings, states, actions, init))
        return self

    def uncertainty(self, states):
        return self._ask(UNCERTAINTY, (self.network_, states))

    def _ask(self, kind, body):
        self._inbox.tell((kind, body))
        return self._inbox.get()


def without_callbacks(resolver):
    """A copy of a fitted resolver that pickles quickly: what the report and the figures read,
    without its callbacks and networks."""
    results = copy.copy(resolver)
    results.progress = results.log = results.uncertainty = results.network_ = None
    return results


def _work(inbox, paths, params, source, root, scenario, plots):
    """The worker: read, resolve, draw."""
    from umanip_ros.core.curation import resolver as resolving
    from umanip_ros.core.data import bag_reader
    inputs = bag_reader.read_session(paths, params.state_names, params.action_names, source,
                                     root)
    dataset = inputs[1]
    # All of this while the parent imports torch: telling it what was read waits for it to
    # take it (the pipe holds less than a data set).
    resolving.import_libraries(networks=False)
    pyplot = None
    if plots:
        from umanip_ros.core.curation import plots as figures
        pyplot = threading.Thread(target=figures.pyplot, name='importing matplotlib',
                                  daemon=True)
        pyplot.start()
    inbox.tell((READ, inputs))
    out = inbox.get()
    t = time.monotonic()
    resolver = resolving.ConflictResolver.from_params(
        params, log=lambda line: inbox.tell((LOG, line)),
        uncertainty=functools.partial(RemoteUncertainty, inbox)).fit(
        dataset.states, dataset.actions, dataset.episodes)
    results = without_callbacks(resolver)
    inbox.tell((RESOLVED, (results, time.monotonic() - t)))
    if not plots:
        return [], {}
    t = time.monotonic()
    pyplot.join()
    paths = figures.plot_curation(out, dataset, results, scenario)
    busy = time.monotonic() - t
    kind, folders = inbox.get()
    _expect(kind, SAVED)
    t = time.monotonic()
    from umanip_ros.core.policy import load_policy
    policies = {name: load_policy(folder) for name, folder in folders.items()}
    paths.append(figures.plot_vector_fields(out / figures.VECTOR_FIELD, dataset, policies,
                                            results.keep_, scenario))
    return [str(p) for p in paths], {'plots_s': busy + time.monotonic() - t}
