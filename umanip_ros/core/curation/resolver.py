"""Conflict resolution for demonstrations with equivalent action choices (paper, Algorithm 1).

The steps, each a function below (or in :mod:`~umanip_ros.core.curation.decisions`) tested on
its own:

1. ``AleatoricUncertainty`` gives each sample an uncertainty (Frobenius norm of the variances).
2. ``select_uncertain``: the samples above ``tau``.
3. ``mean_nn_distance``: eps, the mean nearest-neighbour distance in state space.
4. ``cluster_uncertain``: DBSCAN(eps * m, ``min_samples``) over the uncertain samples' states
   gives the conflict clusters.
5. ``find_action_choices``: a Gaussian KDE (``bandwidth``) over a cluster's actions; its modes are
   the action choices and the densest mode is the chosen action a_s.
6. Removal.  ``variant='paper'`` removes, inside each cluster with more than one choice, the
   samples whose action is farther than ``r`` from a_s: exactly Algorithm 1, with the paper's
   tau = 0.4 unless one is given.

The default ``variant='consistent'`` keeps the steps and changes what they are measured against
and how a cluster is decided:

- **tau relative to the data.**  With ``tau`` unset, the threshold is ``tau_factor`` times the
  noise floor, the median uncertainty of the data set (most samples are where the teacher was
  consistent, so the median is the uncertainty that noise alone gives), and never below
  ``bandwidth**2`` (two action choices closer than about twice the bandwidth are one mode of
  the KDE: less uncertainty than that cannot be told from one choice).  A fixed tau in
  normalised units fires or not depending on how far apart the choices of one data set happen
  to be; a conflict is uncertainty well above what the rest of the same data set shows.
- **Uncertainty at the policy's resolution.**  The mean branch is trained on states jittered
  by ``smoothing`` times the DBSCAN radius (see :mod:`.uncertainty`), so that demonstrations that
  take different choices a few centimetres apart show as a conflict even when there are only
  two of each.
- **eps between demonstrations**, so that the radius measures how densely the demonstrations
  cover the space, not the recording rate.
- **Demonstration-level decisions** (:mod:`.decisions`): each demonstration takes one choice per
  conflict, the choice most demonstrations took is kept (a tie goes to the choice whose
  demonstrations hold the most samples, then to a_s), a demonstration rejected at one conflict
  does not vote at a later one, and conflicts are decided in the order the demonstrations reach
  them.  The demonstrations never rejected form the backbone and are kept whole; of the others
  what agrees with the backbone is kept, and what lies far from it: farther than the extent of
  the conflict region that rejected it, and than ``separation`` DBSCAN radii (it conflicts with
  nothing that is kept, and the paper too keeps everything outside its clusters).  What goes
  is a rejected branch where it runs beside the backbone in another direction.  At least one
  demonstration is therefore kept from its start to its end.
- **Every cluster accounted for.**  Each cluster ends with a ``status``: ``resolved`` (samples
  removed), ``no choice`` (several actions, but every demonstration leaves the region the same
  way: a turn or a merge, not a choice), ``unresolved`` (with the reason), ``single choice`` or
  ``settled`` (an earlier decision removed what conflicted).  Detection repeats on the kept data
  until a pass removes nothing.

All of it runs on internally normalised data (states onto [-1, 1], actions so that their 99th
percentile magnitude is 1 per axis), so that tau, m, r and bandwidth keep the paper's meaning for
data in metres and m/s, and any positive per-axis rescaling gives the same decisions.
"""

from dataclasses import dataclass, field
import importlib

import numpy as np

from umanip_ros.core import checks
from umanip_ros.core.curation import decisions
from umanip_ros.core.curation.params import DEFAULTS, PAPER_TAU, VARIANTS
from umanip_ros.core.policy.normalize import Normalizer, check_xy

# scikit-learn, scipy and torch are imported where they are used: a process that only reads a
# fitted resolver (the parent of ``curate(jobs=2)``, a report) never imports the first two, and
# the process that resolves there never imports torch (``uncertainty``).

#: ``ConflictCluster.status`` values.
RESOLVED = 'resolved'            # a choice was kept and the other choices' samples removed
UNRESOLVED = 'unresolved'        # the demonstrations disagree here, but nothing was removed
NO_CHOICE = 'no choice'          # several actions, but every demonstration leaves the same way
SINGLE_CHOICE = 'single choice'  # the KDE found one action choice: nothing conflicts
SETTLED = 'settled'              # an earlier decision already removed what conflicted here


@dataclass
class ActionChoices:
    """The action choices of one cluster, in the action units they were found in."""

    modes: np.ndarray        # (k, da), densest first
    density: np.ndarray      # (k,) KDE density at each mode
    assignment: np.ndarray   # (n,) index of each sample's mode
    counts: np.ndarray       # (k,) samples per mode
    n_choices: int           # modes supported by at least min_samples samples

    @property
    def chosen(self):
        """a_s, the densest action."""
        return self.modes[0]


@dataclass
class ConflictCluster:
    """One cluster found by DBSCAN, with the decision taken in it.

    ``votes[k]`` is how many demonstrations (not rejected before) took choice ``k`` (an index
    into ``modes``); ``choice_of`` maps every demonstration that passed to its choice,
    ``followers`` those of them that passed just outside the region.  Actions and ``center`` are
    in the caller's units.
    """

    label: int
    pass_index: int
    members: np.ndarray                  # indices into the fitted samples
    n_choices: int
    chosen_action: np.ndarray            # the kept choice's action (a_s in the paper variant)
    modes: np.ndarray                    # (k, da), caller's units, densest first
    mode_counts: np.ndarray              # (k,) samples per mode
    center: np.ndarray = None            # mean state of the members
    status: str = ''
    reason: str = ''
    removed: int = 0
    rejected_episodes: list = field(default_factory=list)
    choice_of: dict = field(default_factory=dict)
    followers: list = field(default_factory=list)
    votes: np.ndarray = None
    kept_choice: int = None
    tie: bool = False
    near: float = None                   # normalised: a rejected branch this close is beside it

    @property
    def is_conflict(self):
        """Algorithm 1's condition: 3 or more samples and more than one action choice."""
        return len(self.members) >= 3 and self.n_choices > 1

    def summary(self):
        """One line for the log."""
        line = (f'cluster {self.label} (pass {self.pass_index}, {len(self.members)} samples '
                f'around {np.round(self.center, 3).tolist()}, {self.n_choices} action '
                f'choice(s)): {self.status}')
        if self.votes is not None:
            votes = ' against '.join(str(v) for v in sorted(self.votes[self.votes > 0],
                                                            reverse=True))
            line += f'; demonstrations per choice {votes}' + (' (a tie)' if self.tie else '')
        if self.removed:
            line += (f'; removed {self.removed} samples of demonstrations '
                     f'{self.rejected_episodes}')
        return line + (f': {self.reason}' if self.reason else '')

    def to_dict(self):
        return {
            'label': int(self.label), 'pass': int(self.pass_index), 'size': int(len(self.members)),
            'center': None if self.center is None else self.center.tolist(),
            'n_choices': int(self.n_choices), 'conflict': bool(self.is_conflict),
            'status': self.status, 'reason': self.reason,
            'chosen_action': self.chosen_action.tolist(), 'modes': self.modes.tolist(),
            'mode_counts': self.mode_counts.astype(int).tolist(),
            'votes': None if self.votes is None else self.votes.astype(int).tolist(),
            'kept_choice': self.kept_choice, 'tie': bool(self.tie),
            'choice_of': {str(e): int(c) for e, c in sorted(self.choice_of.items())},
            'followers': [int(e) for e in self.followers],
            'near': None if self.near is None else float(self.near),
            'removed': int(self.removed),
            'rejected_episodes': [int(e) for e in self.rejected_episodes],
        }


def import_libraries(networks=True):
    """Import what :meth:`ConflictResolver.fit` needs now rather than at its first use:
    scikit-learn and scipy, and with ``networks`` the uncertainty's torch.  For a process that
    fits later and should not keep anyone waiting then (a node's first job), or that has time
    now (the worker of ``curate(jobs=2)``, which leaves the networks to its parent)."""
    names = ['scipy.spatial', 'sklearn.cluster', 'sklearn.neighbors']
    if networks:
        names.append('umanip_ros.core.curation.uncertainty')
    for name in names:
        importlib.import_module(name)


# ----------------------------------------------------------------------------- the steps

def select_uncertain(uncertainty, tau):
    """Step 2: the samples whose uncertainty is above tau."""
    return np.asarray(uncertainty) > tau


def mean_nn_distance(states, episodes=None):
    """Step 3: eps, the mean distance from each sample to its nearest neighbour.

    With ``episodes``, the neighbour is sought in the *other* demonstrations only.  Within one
    demonstration the nearest sample is the next one in time, so the plain eps measures the
    recording rate rather than how densely the demonstrations cover the state space; the
    between-demonstration distance does not change when the same motion is recorded at 10 Hz or
    at 1 kHz.
    """
    from scipy.spatial import cKDTree
    states = np.asarray(states, dtype=np.float64)
    if len(states) < 2:
        return 0.0
    if episodes is None or len(np.unique(episodes)) < 2:
        d, _ = cKDTree(states).query(states, k=2)
        return float(np.mean(d[:, 1]))
    tree = cKDTree(states)
    dist = np.full(len(states), np.inf)
    todo = np.arange(len(states))
    k = 16
    # Ask for ever more neighbours until one from another demonstration turns up; only the
    # samples still without one are asked again.
    while len(todo) and k <= 1024:
        k_eff = min(k, len(states))
        d, i = tree.query(states[todo], k=k_eff)
        other = episodes[i] != episodes[todo][:, None]
        found = other.any(axis=1)
        first = np.argmax(other, axis=1)
        dist[todo[found]] = d[found, first[found]]
        todo = todo[~found]
        if k_eff == len(states):
            break
        k *= 4
    for e in np.unique(episodes[todo]):
        rows = todo[episodes[todo] == e]
        dist[rows] = cKDTree(states[episodes != e]).query(states[rows], k=1)[0]
    return float(np.mean(dist))


def cluster_uncertain(states, uncertain, radius, min_samples=3):
    """Step 4: DBSCAN over the uncertain samples' states; -1 for samples in no cluster."""
    labels = np.full(len(states), -1, dtype=np.int64)
    idx = np.flatnonzero(uncertain)
    if len(idx) >= min_samples and radius > 0:
        from sklearn.cluster import DBSCAN
        labels[idx] = DBSCAN(eps=radius, min_samples=min_samples).fit(states[idx]).labels_
    return labels


def find_action_choices(actions, bandwidth, min_samples=3, max_seeds=400, max_support=4000,
                        random_state=0):
    """Step 5: the modes of a Gaussian KDE over a cluster's actions.

    The KDE is scikit-learn's ``KernelDensity``; its modes are found by Gaussian mean shift (the
    fixed-point iteration of the same kernel) from a subsample of the actions, merged when closer
    than ``bandwidth``, and ordered by density, so ``modes[0]`` is a_s.
    """
    actions = np.asarray(actions, dtype=np.float64)
    rng = np.random.default_rng(random_state)
    support = actions if len(actions) <= max_support else \
        actions[rng.choice(len(actions), max_support, replace=False)]
    seeds = support if len(support) <= max_seeds else \
        support[rng.choice(len(support), max_seeds, replace=False)]
    points = _mean_shift(seeds, support, bandwidth)

    modes = []
    for p in points:
        if not any(np.linalg.norm(p - q) < bandwidth for q in modes):
            modes.append(p)
    modes = np.array(modes)
    from sklearn.neighbors import KernelDensity
    kde = KernelDensity(kernel='gaussian', bandwidth=bandwidth).fit(support)
    density = np.exp(kde.score_samples(modes))
    order = np.argsort(-density, kind='stable')
    modes, density = modes[order], density[order]
    assignment = np.argmin(((actions[:, None, :] - modes[None]) ** 2).sum(-1), axis=1)
    counts = np.bincount(assignment, minlength=len(modes))
    return ActionChoices(modes, density, assignment, counts, int(np.sum(counts >= min_samples)))


def _mean_shift(seeds, support, bandwidth, iterations=200, tol=1e-7):
    x = seeds.copy()
    inv = 1.0 / (2.0 * bandwidth ** 2)
    columns = [support[:, k] for k in range(support.shape[1])]
    for _ in range(iterations):
        # The squared distances of every seed to every support point, one axis at a time:
        # the sum of ((x - support) ** 2) over the last axis, without its 3-D temporaries.
        d = np.subtract.outer(x[:, 0], columns[0])
        d *= d
        for k in range(1, len(columns)):
            e = np.subtract.outer(x[:, k], columns[k])
            e *= e
            d += e
        np.negative(d, out=d)
        d *= inv
        w = np.exp(d, out=d)
        new = (w @ support) / np.maximum(w.sum(axis=1, keepdims=True), 1e-300)
        done = np.max(np.abs(new - x)) < tol
        x = new
        if done:
            break
    return x


def outside_choice(actions, chosen, r):
    """Step 6 (paper): the actions farther than r from the chosen action a_s."""
    return np.linalg.norm(np.asarray(actions) - chosen, axis=1) > r


# ----------------------------------------------------------------------------- the estimator

class ConflictResolver:
    """Detect and resolve conflicting demonstrations (scikit-learn style estimator).

    Parameters
    ----------
    tau : float or None
        Uncertainty threshold (normalised action units squared); None or 0 adapts it to the
        data (``tau_factor`` times the noise floor; the paper variant then uses 0.4).
    m : float
        DBSCAN radius as a multiple of eps.
    r : float
        Radius around a_s of the kept action choice (paper variant); ``3 r`` is the action
        distance under which two samples agree (default variant, unless ``rejoin_tol``).
    bandwidth : float
        Gaussian KDE bandwidth in the normalised action space.
    min_samples : int
        DBSCAN's minimum samples, and the smallest cluster / action choice that counts.
    variant : {'consistent', 'paper'}
        ``'paper'`` is exactly Algorithm 1; ``'consistent'`` (default) is described in the module
        docstring.
    max_passes : int
        Most detection passes of the consistent variant.
    tau_factor : float
        How many times the noise floor an adapted tau is.
    smoothing : float
        Noise on the uncertainty's mean branch, as a multiple of the DBSCAN radius (consistent
        variant; the paper variant trains on the exact states).
    separation : float or None
        A rejected demonstration keeps its samples farther from every backbone sample than this
        many DBSCAN radii, or than the extent of the conflict region that rejected it if that
        is more (None: only what agrees with the backbone is kept).
    rejoin_tol : float or None
        Action distance (normalised) under which two samples agree; default ``3 * r``.
    hidden, uncertainty_steps, batch_size, lr
        Passed to ``AleatoricUncertainty`` (``uncertainty_steps`` for each branch).
    refine_steps : int or None
        Steps of each branch when training continues from the previous pass's networks; default
        a third of ``uncertainty_steps``.
    warm_start : bool
        Start the first pass from the networks of the previous call to :meth:`fit` (the same
        state and action dimensions): curating a session again after one more demonstration
        costs a fraction of the first curation.
    warm_steps : int or None
        Steps of each branch in every pass of a warm-started fit; default a sixth of
        ``uncertainty_steps``.  The networks start where the data were one demonstration ago,
        so little training is left; on the shipped scenarios a sixth rejected the same
        demonstrations as a third did (``scripts/benchmark.py`` measures it).
    random_state : int
    progress : callable, optional
        ``progress(label, step, steps, loss, eta_s)`` during training.
    log : callable, optional
        ``log(line)``: one line per cluster and per pass.
    uncertainty : callable, optional
        Makes the estimator of each pass, called as ``AleatoricUncertainty`` is (the default,
        which trains in this process); what it makes has ``fit(states, actions, init)``,
        ``uncertainty(states)`` and ``network_``.  ``curate(jobs=2)`` gives one that trains
        in another process (:mod:`.parallel`).

    Attributes
    ----------
    tau_ : float
        The threshold used.
    noise_floor_ : float
        Median first-pass uncertainty (what an adapted tau is measured against).
    uncertainty_ : (N,) float
        First-pass uncertainty of every sample.
    uncertain_ : (N,) bool
        ``uncertainty_ > tau_``.
    labels_ : (N,) int
        Cluster of each sample (unique over passes), -1 outside every cluster.
    keep_ : (N,) bool
        The curated data set.
    clusters_ : list of ConflictCluster
    eps_ : float
        Mean nearest-neighbour distance (normalised state units).
    passes_ : list of dict
        Per pass: samples, uncertain, clusters, conflicts, resolved, removed.
    rejected_ : dict
        Demonstration -> label of the cluster that first rejected it (default variant).
    state_normalizer_, action_normalizer_ : Normalizer
    network_ : SplitNetwork
        The first pass's uncertainty networks (what ``warm_start`` starts from).
    """

    def __init__(self, tau=DEFAULTS.tau or None, m=DEFAULTS.m, r=DEFAULTS.r,
                 bandwidth=DEFAULTS.bandwidth, min_samples=DEFAULTS.min_samples,
                 variant=DEFAULTS.variant, max_passes=DEFAULTS.max_passes,
                 tau_factor=DEFAULTS.tau_factor, smoothing=1.0, separation=3.0,
                 rejoin_tol=None,
                 hidden=(64, 64), uncertainty_steps=DEFAULTS.uncertainty_steps, batch_size=256,
                 lr=0.02, refine_steps=None, warm_start=False, warm_steps=None,
                 random_state=DEFAULTS.random_state, progress=None, log=None,
                 uncertainty=None):
        self.tau = tau
        self.m = m
        self.r = r
        self.bandwidth = bandwidth
        self.min_samples = min_samples
        self.variant = variant
        self.max_passes = max_passes
        self.tau_factor = tau_factor
        self.smoothing = smoothing
        self.separation = separation
        self.rejoin_tol = rejoin_tol
        self.hidden = hidden
        self.uncertainty_steps = uncertainty_steps
        self.batch_size = batch_size
        self.lr = lr
        self.refine_steps = refine_steps
        self.warm_start = warm_start
        self.warm_steps = warm_steps
        self.random_state = random_state
        self.progress = progress
        self.log = log
        self.uncertainty = uncertainty

    @classmethod
    def from_params(cls, params, **kwargs):
        """A resolver set up from :class:`CurationParams` (``kwargs``: the other arguments)."""
        return cls(tau=params.tau or None, m=params.m, r=params.r, bandwidth=params.bandwidth,
                   min_samples=params.min_samples, variant=params.variant,
                   max_passes=params.max_passes, tau_factor=params.tau_factor,
                   uncertainty_steps=params.uncertainty_steps,
                   random_state=params.random_state, **kwargs)

    def _check_params(self):
        for name in ('m', 'r', 'bandwidth', 'tau_factor', 'lr'):
            checks.positive(getattr(self, name), name)
        if self.tau is not None:
            checks.non_negative(self.tau, 'tau')
        checks.non_negative(self.smoothing, 'smoothing')
        if self.separation is not None:
            checks.positive(self.separation, 'separation')
        for name in ('min_samples', 'max_passes', 'uncertainty_steps', 'batch_size'):
            checks.integer(getattr(self, name), name)
        for name in ('refine_steps', 'warm_steps'):
            if getattr(self, name) is not None:
                checks.integer(getattr(self, name), name)
        if self.rejoin_tol is not None:
            checks.positive(self.rejoin_tol, 'rejoin_tol')
        checks.one_of(self.variant, 'variant', VARIANTS)

    def threshold(self, uncertainty):
        """The tau for a data set whose first-pass uncertainty is ``uncertainty``."""
        if self.tau:
            return float(self.tau)
        if self.variant == 'paper':
            return PAPER_TAU
        return max(self.tau_factor * float(np.median(uncertainty)), self.bandwidth ** 2)

    def fit(self, states, actions, episodes=None):
        """Find the conflicts in (states, actions) and decide what to keep; returns self."""
        self._check_params()
        states, actions, episodes = check_xy(states, actions, episodes)
        # The decisions walk each demonstration in time order: group the rows by demonstration
        # (stable, so time order within one is kept) and undo it for the outputs.
        order = np.arange(len(states)) if episodes is None else \
            np.argsort(episodes, kind='stable')
        self.state_normalizer_ = Normalizer.fit_range(states)
        self.action_normalizer_ = Normalizer.fit_maxabs(actions)
        zs = _quantize(self.state_normalizer_.transform(states[order]))
        za = _quantize(self.action_normalizer_.transform(actions[order]))
        ep = None if episodes is None else episodes[order]
        keep, labels, u = self._fit_sorted(zs, za, ep)
        back = np.empty_like(order)
        back[order] = np.arange(len(order))
        self.keep_, self.labels_, self.uncertainty_ = keep[back], labels[back], u[back]
        for c in self.clusters_:
            c.members = np.sort(order[c.members])
        self.uncertain_ = select_uncertain(self.uncertainty_, self.tau_)
        return self

    def _fit_sorted(self, zs, za, episodes):
        paper = self.variant == 'paper'
        consistent = not paper and episodes is not None
        n = len(zs)
        self.eps_ = mean_nn_distance(zs, episodes if consistent else None)
        radius = self.eps_ * self.m
        keep = np.ones(n, dtype=bool)
        labels = np.full(n, -1, dtype=np.int64)
        self.clusters_, self.passes_, self.rejected_ = [], [], {}
        self._far = {}
        steps = self.uncertainty_steps
        refine = self.refine_steps or max(steps // 3, 1)
        previous = getattr(self, 'network_', None) if self.warm_start else None
        if previous is not None and (previous.mean[0].in_features != zs.shape[1]
                                     or previous.mean[-1].out_features != za.shape[1]):
            previous = None
        if previous is not None:
            refine = self.warm_steps or max(steps // 6, 1)
        make = self.uncertainty
        if make is None:
            from umanip_ros.core.curation.uncertainty import AleatoricUncertainty as make
        first_u = None
        for p in range(1 if paper else self.max_passes):
            idx = np.flatnonzero(keep)
            if len(idx) < self.min_samples:
                break
            estimator = make(
                self.hidden, refine if previous is not None else steps,
                refine if previous is not None else steps, self.batch_size, self.lr,
                smoothing=0.0 if paper else self.smoothing * radius,
                random_state=None if self.random_state is None else self.random_state + p,
                progress=self.progress)
            u = estimator.fit(zs[idx], za[idx], init=previous).uncertainty(zs[idx])
            previous = estimator.network_
            if p == 0:
                self.network_ = estimator.network_
                first_u = u
                self.noise_floor_ = float(np.median(u))
                self.tau_ = self.threshold(u)
            uncertain = select_uncertain(u, self.tau_)
            local = cluster_uncertain(zs[idx], uncertain, radius, self.min_samples)
            if consistent:
                local = decisions.merge_overlapping(zs[idx], local, 2.0 * radius)
            removed_before = int(np.sum(~keep))
            first = len(self.clusters_)
            # Earlier decisions change later conflicts (which side of the first obstacle decides
            # where the demonstrations arrive at the second), so decide in the order visited.
            order = decisions.visit_order(local, episodes[idx]) if consistent else \
                range(local.max() + 1)
            for lab in order:
                members = idx[local == lab]
                cluster = self._decide(len(self.clusters_), p, members, za, zs, keep,
                                       episodes if consistent else None, radius)
                fresh = members[labels[members] == -1]
                labels[fresh] = cluster.label
                self.clusters_.append(cluster)
                self._say(cluster.summary())
            removed = int(np.sum(~keep)) - removed_before
            mine = self.clusters_[first:]
            self.passes_.append({'pass': p, 'samples': int(len(idx)),
                                 'uncertain': int(uncertain.sum()), 'clusters': len(mine),
                                 'conflicts': sum(c.is_conflict for c in mine),
                                 'resolved': sum(c.status == RESOLVED for c in mine),
                                 'removed': removed})
            self._say(f'pass {p}: {int(uncertain.sum())} of {len(idx)} samples above tau '
                      f'{self.tau_:.3g}, {len(mine)} cluster(s), removed {removed}')
            if removed == 0:
                break
        return keep, labels, first_u

    def _say(self, line):
        if self.log is not None:
            self.log(line)

    def _tol(self):
        return 3.0 * self.r if self.rejoin_tol is None else float(self.rejoin_tol)

    def _decide(self, label, pass_index, members, za, zs, keep, episodes, radius):
        """Find a cluster's action choices and remove the rejected ones from ``keep``."""
        # A decision taken earlier may already have removed some members.
        live = members[keep[members]]
        center = self.state_normalizer_.inverse(zs[members].mean(axis=0))
        if len(live) < self.min_samples:
            return ConflictCluster(label, pass_index, members, 0, np.full(za.shape[1], np.nan),
                                   np.zeros((0, za.shape[1])), np.zeros(0, dtype=np.int64),
                                   center=center, status=SETTLED,
                                   reason='an earlier decision removed its samples')
        a_n = self.action_normalizer_
        choices = find_action_choices(za[live], self.bandwidth, self.min_samples,
                                      random_state=self.random_state)
        cluster = ConflictCluster(label, pass_index, members, choices.n_choices,
                                  a_n.inverse(choices.chosen), a_n.inverse(choices.modes),
                                  choices.counts, center=center)
        if not cluster.is_conflict:
            cluster.status, cluster.reason = SINGLE_CHOICE, ''
            return cluster
        if episodes is None:
            drop = live[outside_choice(za[live], choices.chosen, self.r)]
            cluster.removed = int(np.sum(keep[drop]))
            keep[drop] = False
            cluster.status = RESOLVED if cluster.removed else UNRESOLVED
            if not cluster.removed:
                cluster.reason = f'no sample of it is farther than r = {self.r:g} from a_s'
            return cluster
        self._decide_by_demonstration(cluster, live, choices, za, zs, keep, episodes, radius)
        return cluster

    def _decide_by_demonstration(self, cluster, live, choices, za, zs, keep, episodes, radius):
        tol = self._tol()
        region = decisions.region_of(zs, live, np.flatnonzero(keep), radius)
        supported = np.flatnonzero(choices.counts >= self.min_samples)
        # Two modes that agree (closer than the agreement tolerance) are one choice: each mode
        # stands for the densest supported mode it agrees with.
        same = {k: next(j for j in supported
                        if np.linalg.norm(choices.modes[k] - choices.modes[j]) <= tol or j == k)
                for k in supported}
        sq = ((za[region, None, :] - choices.modes[supported][None]) ** 2).sum(-1)
        taken = decisions.exit_choices(np.argmin(sq, axis=1), episodes[region])
        taken = {e: int(same[supported[c]]) for e, c in taken.items()}
        if len(set(taken.values())) < 2:
            cluster.choice_of = taken
            cluster.status = NO_CHOICE
            cluster.reason = ('every demonstration leaves the region with the same action: '
                              'a turn or a merge, not a choice')
            return
        followers = decisions.follower_choices(zs, za, episodes, keep, taken, radius, tol)
        taken.update(followers)
        cluster.choice_of, cluster.followers = taken, sorted(followers)
        # A demonstration rejected at an earlier conflict does not vote again.  If every one that
        # passes here was rejected before, this is a conflict between the parts of rejected
        # branches that lie far from the backbone: they all vote, and whoever loses keeps only
        # what agrees with the backbone.
        voters = [e for e in taken if e not in self.rejected_]
        among_rejected = not voters
        voters = voters or list(taken)
        votes = np.bincount([taken[e] for e in voters], minlength=len(choices.modes))
        tied = np.flatnonzero(votes == votes.max())
        # A tie goes to the choice whose demonstrations hold the most samples (so that the
        # least is removed), then to the densest (modes are densest first).
        held = {c: int(np.sum(keep & np.isin(episodes, [e for e in voters if taken[e] == c])))
                for c in tied}
        chosen = int(max(tied, key=lambda c: (held[c], -c)))
        cluster.votes, cluster.kept_choice, cluster.tie = votes, chosen, len(tied) > 1
        cluster.chosen_action = self.action_normalizer_.inverse(choices.modes[chosen])
        cluster.rejected_episodes = sorted(e for e, c in taken.items() if c != chosen)
        for e in cluster.rejected_episodes:
            self.rejected_.setdefault(e, cluster.label)
        if among_rejected:
            # Their branches here conflict with each other: the losers keep only what agrees.
            for e in cluster.rejected_episodes:
                self._far[e] = np.inf
            cluster.reason = ('a conflict between branches of demonstrations rejected before, '
                              'far from the kept route')
        elif self.separation is not None:
            # A rejected branch is beside the conflict while it is within the conflict region's
            # own extent of the backbone (or separation radii, if that is more): demonstrations
            # that started a region's width apart took the same decision.
            extent = float(np.linalg.norm(zs[region].max(axis=0) - zs[region].min(axis=0)))
            near = max(self.separation * radius, extent)
            cluster.near = near
            for e in cluster.rejected_episodes:
                self._far[e] = max(self._far.get(e, 0.0), near)
        drop = decisions.sweep(zs, za, episodes, keep, self.rejected_, radius, tol, self._far)
        cluster.removed = int(len(drop))
        if cluster.removed:
            cluster.status = RESOLVED
        else:
            cluster.status = SETTLED
            cluster.reason = ('the demonstrations it rejects had nothing left here: an earlier '
                              'decision removed their branch')

    @property
    def conflict_clusters_(self):
        """Clusters that meet Algorithm 1's condition (3+ samples, 2+ action choices)."""
        return [c for c in self.clusters_ if c.is_conflict]

    @property
    def resolved_(self):
        """Clusters whose decision removed samples."""
        return [c for c in self.clusters_ if c.status == RESOLVED]

    @property
    def unresolved_(self):
        """Clusters where the demonstrations disagree but nothing was removed (with a reason)."""
        return [c for c in self.clusters_ if c.status == UNRESOLVED]


def _quantize(z):
    # Rounding far below any meaningful precision makes data that differ only by the float
    # rounding of a per-axis rescale bit-identical, so the scaled and unscaled fits agree exactly.
    return np.round(z, 9)
