"""Fast point-mass evaluation of a policy on a scenario: the paper's 20 trials without a robot.

The end effector is modelled as a point that follows the commanded velocity exactly (the iiwa's
Cartesian velocity controller at these speeds), clamped to ``evaluation.max_speed``.  All trials
roll out together, with one batched policy call per control step.  A trial succeeds when the
point reaches the goal region without ever touching an obstacle inflated by
``evaluation.clearance``; touching one ends the trial as a collision; otherwise it times out at
``evaluation.timeout_s``.  Timeouts that barely moved during the last ``evaluation.stall_window_s``
are also counted as stalls: the failure of a policy that averages two action choices into
almost nothing.  In a 3-D scenario the point moves in (x, y, z); everything else is the same.
"""

import math
from dataclasses import dataclass, field

import numpy as np

from umanip_ros.core import checks
from umanip_ros.core.errors import DataError
from umanip_ros.core.robot.control import clamp_norm

OUTCOMES = ('success', 'collision', 'timeout')
STALL_SPEED_FRACTION = 0.05
# The evaluator's start points come from their own random stream, apart from the teacher's.
STREAM_EVAL = 0x6576616C


@dataclass
class EvaluationResult:
    """What :func:`evaluate` found.

    Attributes
    ----------
    scenario : str
    trials, successes, collisions, timeouts, stalls : int
        ``successes + collisions + timeouts == trials``; ``stalls`` counts timeouts only.
    outcomes : list of str
        Per trial: ``'success'``, ``'collision'`` or ``'timeout'``.
    stalled : (trials,) bool
    durations_s : (trials,) float
        When each trial ended (the timeout for timeouts).
    starts : (trials, dims) float
        Start positions in metres: (x, y), in a 3-D scenario (x, y, z).
    paths : list of (T_i, dims) arrays, or None
        Each trial's positions in metres, start included, up to where it ended.
    """

    scenario: str
    trials: int
    successes: int
    collisions: int
    timeouts: int
    stalls: int
    outcomes: list
    stalled: np.ndarray
    durations_s: np.ndarray
    starts: np.ndarray
    paths: list = field(default=None, repr=False)

    @property
    def success_rate(self):
        return self.successes / self.trials if self.trials else 0.0

    def to_dict(self):
        """Everything but the paths, as plain Python types (for JSON / YAML reports)."""
        return {'scenario': self.scenario, 'trials': self.trials, 'successes': self.successes,
                'collisions': self.collisions, 'timeouts': self.timeouts, 'stalls': self.stalls,
                'success_rate': self.success_rate, 'outcomes': list(self.outcomes),
                'stalled': self.stalled.tolist(), 'durations_s': self.durations_s.tolist(),
                'starts': self.starts.tolist()}


def evaluation_starts(scenario, n_trials=None, seed=None):
    """The evaluator's default start points: ``n_trials`` from the start region, (n, dims) m.

    Deterministic per ``seed`` (default ``evaluation.seed``) and drawn from a stream of their
    own, so they differ from the teacher's start points even where the seeds coincide.
    """
    ev = scenario.evaluation
    n = ev.trials if n_trials is None else checks.integer(n_trials, 'n_trials')
    seed = ev.seed if seed is None else checks.integer(seed, 'seed', low=0)
    return scenario.sample_starts(n, np.random.default_rng([seed, STREAM_EVAL]))


def evaluate(policy_fn, scenario, n_trials=None, seed=None, starts=None, dt=None,
             record_paths=True):
    """Roll ``policy_fn`` out on a point mass from many starts at once.

    Parameters
    ----------
    policy_fn : callable
        Maps (N, dims) positions in metres to (N, dims) velocities in m/s (e.g.
        ``policy.predict``): (x, y) -> (vx, vy), in a 3-D scenario (x, y, z) -> (vx, vy, vz).
        It is called once per step with all N trials; row i is always trial i (finished trials
        stay where they ended and their commands are ignored), so a stateful closed-loop
        policy can keep one controller per row.
    scenario : Scenario
    n_trials, seed : int, optional
        How many start points to draw and from which seed (defaults ``evaluation.trials`` and
        ``evaluation.seed``); ignored when ``starts`` is given.
    starts : (N, dims) array, optional
        Start positions in metres.
    dt : float, optional
        Control period in s (default one period at ``teacher.rate_hz``, the demonstrations').
    record_paths : bool
        Keep each trial's path (memory: steps x trials x dims x 8 bytes).

    Returns
    -------
    EvaluationResult
    """
    ev = scenario.evaluation
    if starts is None:
        starts = evaluation_starts(scenario, n_trials, seed)
    dims = scenario.dims
    starts = np.array(starts, dtype=np.float64)
    if starts.ndim != 2 or starts.shape[1] != dims or len(starts) == 0:
        raise DataError(f'evaluate: starts must be an (N, {dims}) array of metres for the '
                        f'{dims}-D scenario {scenario.name!r}, got {starts.shape}')
    if not np.all(np.isfinite(starts)):
        raise DataError('evaluate: starts holds NaN or inf')
    dt = 1.0 / scenario.teacher.rate_hz if dt is None else checks.positive(dt, 'dt')

    n = len(starts)
    steps = int(math.ceil(ev.timeout_s / dt - 1e-9))
    window = min(max(int(round(ev.stall_window_s / dt)), 1), steps)
    # Positions at every step when paths are kept, otherwise a ring buffer long enough to look
    # back one stall window.
    keep = steps + 1 if record_paths else window + 1
    history = np.empty((keep, n, dims))
    pos = starts.copy()
    history[0] = pos

    outcome = np.full(n, 'timeout', dtype=object)
    end_step = np.full(n, steps)
    active = np.ones(n, dtype=bool)
    _settle(scenario, pos, active, outcome, end_step, 0)

    last = 0
    for k in range(1, steps + 1):
        if not active.any():
            break
        last = k
        v = np.asarray(policy_fn(pos.copy()), dtype=np.float64)
        if v.shape != (n, dims):
            raise DataError(f'evaluate: policy_fn returned shape {v.shape} for {n} positions; '
                            f'expected ({n}, {dims}) velocities in m/s')
        if not np.all(np.isfinite(v[active])):
            raise DataError(f'evaluate: policy_fn returned NaN or inf at step {k}')
        v = clamp_norm(v, ev.max_speed)
        v[~active] = 0.0
        pos = pos + v * dt
        history[k % keep] = pos
        _settle(scenario, pos, active, outcome, end_step, k)

    timed_out = outcome == 'timeout'
    # Net progress over the last window, so that dithering on the spot is a stall too.
    # (Only timeouts can stall, and they ran to the last step; if every trial ended early the
    # rows of history past the last step were never written.)
    stalled = np.zeros(n, dtype=bool)
    if timed_out.any():
        back = history[(last - window) % keep]
        net_speed = np.linalg.norm(pos - back, axis=1) / (window * dt)
        stalled = timed_out & (net_speed < STALL_SPEED_FRACTION * ev.max_speed)

    paths = None
    if record_paths:
        paths = [history[:end_step[i] + 1, i].copy() for i in range(n)]
    outcomes = [str(o) for o in outcome]
    return EvaluationResult(
        scenario=scenario.name, trials=n, successes=outcomes.count('success'),
        collisions=outcomes.count('collision'), timeouts=outcomes.count('timeout'),
        stalls=int(stalled.sum()), outcomes=outcomes, stalled=stalled,
        durations_s=end_step * dt, starts=starts, paths=paths)


def _settle(scenario, pos, active, outcome, end_step, k):
    # A collision takes precedence: a point that touches an obstacle on its way into the goal
    # has failed.
    hit = active & scenario.collides(pos)
    arrived = active & ~hit & scenario.in_goal(pos)
    outcome[hit] = 'collision'
    outcome[arrived] = 'success'
    end_step[hit | arrived] = k
    active &= ~(hit | arrived)
