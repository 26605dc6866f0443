"""The coach: after every demonstration, what the session's data now say, within seconds.

The teacher at the space mouse learns, while still at the arm, whether the demonstration they
just gave conflicts with the earlier ones, whether a decision hangs on one demonstration (a tie,
a weak majority), and where the data are thin (:mod:`.feedback`).  The coach follows a session
folder (:class:`~umanip_ros.core.data.watch.SessionWatcher`: complete bags only, each read once,
an unreadable one reported once and skipped) and runs the curator's own detection on all
demonstrations so far:

- **a warm update** as soon as a bag appears or goes: :class:`ConflictResolver` with
  ``warm_start``, whose every pass starts from the previous networks with a sixth of the
  training steps (its ``warm_steps``).  It is what makes the answer come within seconds, and it
  may decide a borderline cluster differently from a fit from scratch (the networks differ, so
  a sample near tau may fall on the other side);
- **a confirming fit from scratch** as soon as no new bag is waiting: the curator's exact
  computation on the same bags (the same parameters, seeds and data), so the coach's last
  report is the curator's decision.  It gives way to the next demonstration: when a bag
  appears meanwhile, it stops at its next progress report and the new bag gets a warm update.
  It then replaces the warm chain, so later warm updates start from it.

Each update is handed to ``publish`` (the node: ``~/status``, ``~/markers``) and to the log;
a picture (:func:`.plots.plot_feedback`) is drawn when the coach has nothing more urgent to do,
into ``<session>/coach/demonstrations_NNN.png``.  :class:`CoachLoop` does all of it in a worker
thread whose nice value is raised (on Linux a thread's own), so that on a machine it shares with
the relay and the robot the coach only takes the CPU time nobody else wants; it only reads bags,
so stopping or killing it at any moment loses nothing.
"""

from dataclasses import dataclass
import dataclasses
import os
from pathlib import Path
import threading
import time
import traceback

from umanip_ros.core import checks
from umanip_ros.core.curation import plots
from umanip_ros.core.curation.feedback import build_feedback, Feedback, POSITION
from umanip_ros.core.curation.params import CurationParams
from umanip_ros.core.curation.resolver import ConflictResolver, import_libraries
from umanip_ros.core.data.dataset import Dataset
from umanip_ros.core.data.watch import SessionWatcher
from umanip_ros.core.errors import ConfigError, UmanipError
from umanip_ros.core.robot import iiwa7

#: The coach's subfolder of the session, for its pictures (never searched for bags).
PICTURE_DIR = 'coach'
#: The curation parameters that bear on the detection: the coach's share of the curator's (it
#: trains no policy).
DETECTION = [name for name in CurationParams().to_dict() if name != 'policy_steps']
WARM, SCRATCH = 'warm start', 'from scratch'


@dataclass
class CoachParams:
    """What the coach adds to the curation parameters (defaults: ``config/coach.yaml``)."""

    poll_period: float = 0.1
    min_cover: int = 3
    weak_share: float = 0.2
    max_hints: int = 5
    confirm: bool = True
    pictures: bool = True
    niceness: int = 10

    def validate(self):
        checks.positive(self.poll_period, 'poll_period')
        checks.integer(self.min_cover, 'min_cover')
        checks.integer(self.max_hints, 'max_hints', low=0)
        checks.non_negative(self.weak_share, 'weak_share')
        checks.integer(self.niceness, 'niceness', low=0)
        return self

    def to_dict(self):
        return dataclasses.asdict(self)


#: One line per field, for the node's parameter descriptions.
DESCRIPTIONS = {
    'poll_period': 'seconds between two looks at the session folder',
    'min_cover': 'a start cell or route stretch covered by fewer demonstrations is a hint',
    'weak_share': 'a majority is weak when it leads by at most this share of the votes (or 1)',
    'max_hints': 'coverage hints of each kind (start, route) at most',
    'confirm': 'after a warm update, refit from scratch while no new bag waits',
    'pictures': 'draw a picture per update into <session_dir>/coach/',
    'niceness': 'how much the worker thread lowers its priority (nice)',
}


class Superseded(UmanipError):
    """A confirming fit gave way to a new demonstration."""


class Coach:
    """Fits the session's demonstrations and says what they show (no threads, no ROS).

    Parameters
    ----------
    params : CurationParams
        The curator's parameters (the same as the curator's, for the same decisions).
    coach : CoachParams
    scenario : Scenario, optional
        Drawn under the pictures.
    """

    def __init__(self, params=None, coach=None, scenario=None):
        self.params = (params or CurationParams()).validate()
        self.coach = (coach or CoachParams()).validate()
        self.scenario = scenario
        self.resolver = None
        self.updates = 0
        self.last = None     # (Feedback, dataset, resolver) of the latest update
        import_libraries()   # now, not in the first demonstration's feedback

    def columns(self):
        """The pose fields read from each bag: the state's, then x, y, z for the markers."""
        names = list(self.params.state_names)
        return names + [f for f in POSITION if f not in names]

    def update(self, full, skipped=None, session_dir='', from_scratch=False, superseded=None):
        """Fit all demonstrations of ``full`` (read with :meth:`columns`); a :class:`Feedback`.

        ``superseded()`` is asked at every progress report of a fit from scratch; when it is
        true the fit stops with :class:`Superseded`.
        """
        t0 = time.monotonic()
        self.updates += 1
        common = {'update': self.updates, 'session_dir': str(session_dir),
                  'skipped': dict(skipped or {})}
        if full is None or len(full) < self.params.min_samples:
            self.last = None
            return Feedback(0 if full is None else full.n_episodes,
                            0 if full is None else len(full), [], fit='', **common)
        ds = len(self.params.state_names)
        dataset = Dataset(full.states[:, :ds], full.actions, full.episodes, full.stamps_ns,
                          full.state_names[:ds], full.action_names, list(full.sources))
        positions = full.states[:, [self.columns().index(f) for f in POSITION]]
        if from_scratch or self.resolver is None:
            def progress(*_):
                if superseded is not None and superseded():
                    raise Superseded('a new demonstration arrived')
            resolver = ConflictResolver.from_params(self.params, progress=progress)
            resolver.fit(dataset.states, dataset.actions, dataset.episodes)
            # The fit from scratch is where the warm chain goes on from.
            resolver.progress, resolver.warm_start = None, True
            self.resolver, fit = resolver, SCRATCH
        else:
            resolver = self.resolver
            resolver.fit(dataset.states, dataset.actions, dataset.episodes)
            fit = WARM
        c = self.coach
        feedback = build_feedback(resolver, dataset, positions, c.min_cover, c.weak_share,
                                  c.max_hints, fit=fit, fit_s=time.monotonic() - t0, **common)
        self.last = (feedback, dataset, resolver)
        return feedback

    def picture(self, path):
        """Draw the latest update into ``path`` (its folder made if needed); returns the path,
        None without an update to draw."""
        if self.last is None:
            return None
        feedback, dataset, resolver = self.last
        path = Path(path)
        path.parent.mkdir(exist_ok=True)
        return plots.plot_feedback(path, dataset, resolver, feedback, self.scenario)


class CoachLoop:
    """The coach's worker: polls the session, updates, publishes, draws (module docstring).

    Parameters
    ----------
    session_dir : path
        The folder the relay records into (``<output_dir>/<session>``).
    coach : Coach
    publish : callable
        ``publish(feedback)``, from the worker thread, after each update.
    log : callable, optional
        ``log(level, line)``; level ``'info'``, ``'warn'`` or ``'error'``.
    source : BagSource, optional
        Where the bags hold the samples (default: the schema's topics, poses from the iiwa 7's
        joint states where a bag has none, as the curator reads them).
    """

    def __init__(self, session_dir, coach, publish, log=None, source=None):
        self.coach = coach
        self.publish = publish
        self.log = log or (lambda level, line: None)
        self.watcher = SessionWatcher(session_dir, coach.columns(), coach.params.action_names,
                                      source or iiwa7.bag_source(), skip=(PICTURE_DIR,))
        self.picture_dir = self.watcher.session_dir / PICTURE_DIR
        self._stop = threading.Event()
        self._thread = None
        self._state = None
        self._confirm_due = self._picture_due = False

    def start(self):
        """Run :meth:`step` every ``poll_period`` in a thread of lowered priority."""
        if self._thread is not None:
            raise ConfigError('the coach is running already')
        self._thread = threading.Thread(target=self._run, name='coach', daemon=True)
        self._thread.start()

    def stop(self, timeout_s=10.0):
        """Ask the worker to stop and wait for it: a confirming fit stops at its next progress
        report, a warm update or a picture in progress runs to its end."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)

    def _run(self):
        try:
            os.nice(self.coach.coach.niceness)
        except OSError as err:
            self.log('warn', f'cannot lower the coach thread priority: {err}')
        while not self._stop.is_set():
            try:
                busy = self.step()
            except Exception:
                # A bug in one update must not end the coaching: say it, go on.
                self.log('error', f'coach update failed:\n{traceback.format_exc()}')
                self._confirm_due = self._picture_due = False
                busy = False
            if not busy:
                self._stop.wait(self.coach.coach.poll_period)

    def step(self):
        """One round: a warm update if the bags changed, else (when no new bag is on its way)
        the confirming fit, else the picture.  Returns whether it did something (then the next
        round comes at once)."""
        first = self._state is None
        state = self.watcher.poll()
        for _, reason in state.failed:
            self.log('warn', f'{reason}; skipped (read again if it changes)')
        if state.failed and not (first or state.changed) and self.coach.last is not None:
            # Nothing new to fit: the last report again, now naming the unreadable bag.
            self.coach.updates += 1
            self._deliver(dataclasses.replace(self.coach.last[0], skipped=dict(state.skipped),
                                              update=self.coach.updates))
            return True
        if first or state.changed or state.failed:
            self._state = state
            self._deliver(self.coach.update(state.dataset(), state.skipped,
                                            self.watcher.session_dir))
            last = self.coach.last
            self._confirm_due = self.coach.coach.confirm and last is not None and \
                not last[0].confirmed
            self._picture_due = self.coach.coach.pictures and last is not None
            return True
        if state.pending:
            return False   # a bag on its way: its update comes first
        if self._confirm_due:
            try:
                feedback = self.coach.update(self._state.dataset(), self._state.skipped,
                                             self.watcher.session_dir, from_scratch=True,
                                             superseded=self._superseded)
            except Superseded:
                if not self._stop.is_set():
                    self.log('info', 'the fit from scratch gave way to a new demonstration')
                return True
            self._confirm_due = False
            self._deliver(feedback)
            self._picture_due = self.coach.coach.pictures
            return True
        if self._picture_due:
            self._picture_due = False
            path = self.coach.picture(self.coach.last[0].picture)
            self.log('info', f'picture: {path}')
            return True
        return False

    def _superseded(self):
        # A new bag, or the node going: either way the confirmation is not wanted now.
        return self._stop.is_set() or self.watcher.changed_since_poll()

    def _deliver(self, feedback):
        if self.coach.coach.pictures and feedback.demonstrations:
            # Named in the status before it is drawn: the picture comes when the coach is idle.
            feedback.picture = str(self.picture_dir /
                                   f'demonstrations_{feedback.demonstrations:03d}.png')
        self.publish(feedback)
        level = 'info'
        for line in feedback.lines():
            self.log(level, line)
