"""Bookkeeping of evaluation trials on the simulated (or real) arm, without ROS.

A trial starts with the arm at rest at a start point and the policy switched on; it ends as a
``success`` when the end effector enters the scenario's goal region without having touched
anything, as a ``collision`` at the first contact report, and as a ``timeout`` once
``evaluation.timeout_s`` of (sim) time has passed.  :class:`Trial` classifies one trial from the
stream of poses and contact reports; :func:`summarize` turns finished trials into the
:class:`umanip_ros.core.evaluation.pointmass.EvaluationResult` that the offline evaluator returns,
so the tables and plots of both are the same (stalls are timeouts that barely moved during the last
``evaluation.stall_window_s``, as there).
"""

import numpy as np

from umanip_ros.core.errors import DataError
from umanip_ros.core.evaluation.pointmass import STALL_SPEED_FRACTION, EvaluationResult


class Trial:
    """One trial from ``start_s`` (sim time) on: feed it poses and contacts, read :attr:`outcome`.

    Parameters
    ----------
    scenario : Scenario
    start_xy : (2,) array
        Where the trial started (m).
    start_s : float
        The time the policy was switched on (s).
    timeout_s : float, optional
        Default ``scenario.evaluation.timeout_s``.
    """

    def __init__(self, scenario, start_xy, start_s, timeout_s=None):
        self.scenario = scenario
        self.start_xy = np.asarray(start_xy, dtype=np.float64)
        self.start_s = float(start_s)
        self.timeout_s = float(scenario.evaluation.timeout_s if timeout_s is None else timeout_s)
        self.outcome = None
        self.end_s = None
        self.contact = None
        self._times = [self.start_s]
        self._path = [self.start_xy.copy()]

    @property
    def done(self):
        return self.outcome is not None

    @property
    def path(self):
        """(T, 2) positions (m), the start first."""
        return np.array(self._path)

    @property
    def duration_s(self):
        return None if self.end_s is None else self.end_s - self.start_s

    def _end(self, outcome, t_s):
        self.outcome, self.end_s = outcome, float(t_s)
        return outcome

    def pose(self, t_s, xy):
        """A pose at ``t_s``; returns the outcome once the trial has ended, else None."""
        if self.done:
            return self.outcome
        if t_s < self.start_s:
            return None
        xy = np.asarray(xy, dtype=np.float64)
        if xy.shape != (2,) or not np.all(np.isfinite(xy)):
            raise DataError(f'trial: expected a finite (x, y) position, got {xy!r}')
        self._times.append(float(t_s))
        self._path.append(xy)
        if self.scenario.in_goal(xy[None])[0]:
            return self._end('success', t_s)
        return self.tick(t_s)

    def touch(self, t_s, description):
        """A contact report at ``t_s`` (``description`` says what touched what)."""
        if self.done or t_s < self.start_s:
            return self.outcome
        self.contact = description
        return self._end('collision', t_s)

    def tick(self, t_s):
        """The time is ``t_s``: ends the trial as a timeout once ``timeout_s`` has passed."""
        if not self.done and t_s - self.start_s >= self.timeout_s:
            return self._end('timeout', self.start_s + self.timeout_s)
        return self.outcome

    def stalled(self):
        """A timeout whose net speed over the last stall window was under 5 % of max_speed."""
        if self.outcome != 'timeout' or len(self._times) < 2:
            return False
        ev = self.scenario.evaluation
        times = np.array(self._times)
        back = int(np.searchsorted(times, times[-1] - ev.stall_window_s, side='right')) - 1
        back = max(back, 0)
        span = times[-1] - times[back]
        if span <= 0:
            return True
        net = np.linalg.norm(self._path[-1] - self._path[back]) / span
        return bool(net < STALL_SPEED_FRACTION * ev.max_speed)


def summarize(scenario, trials):
    """The finished :class:`Trial` objects as an :class:`EvaluationResult` (paths included)."""
    unfinished = [k for k, t in enumerate(trials) if not t.done]
    if unfinished:
        raise DataError(f'summarize: trials {unfinished} have not ended')
    outcomes = [t.outcome for t in trials]
    return EvaluationResult(
        scenario=scenario.name, trials=len(trials), successes=outcomes.count('success'),
        collisions=outcomes.count('collision'), timeouts=outcomes.count('timeout'),
        stalls=sum(t.stalled() for t in trials), outcomes=outcomes,
        stalled=np.array([t.stalled() for t in trials], dtype=bool),
        durations_s=np.array([t.duration_s for t in trials]),
        starts=np.array([t.start_xy for t in trials]).reshape(-1, 2),
        paths=[t.path for t in trials])
