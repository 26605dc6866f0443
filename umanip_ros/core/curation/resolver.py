"""Conflict resolution for demonstrations with equivalent action choices (paper, Algorithm 1).

The pipeline, every step of which is a function below and tested on its own:

1. ``AleatoricUncertainty`` gives each sample an uncertainty (Frobenius norm of the variances).
2. ``select_uncertain``: the samples above ``tau``.
3. ``mean_nn_distance``: eps, the mean nearest-neighbour distance in state space.
4. ``cluster_uncertain``: DBSCAN(eps * m, ``min_samples``) over the uncertain samples' states
   gives the conflict clusters.
5. ``find_action_choices``: a Gaussian KDE (``bandwidth``) over a cluster's actions; its modes are
   the action choices and the densest mode is the chosen action a_s.
6. Removal.  ``variant='paper'`` removes, inside each cluster with more than one choice, the
   samples whose action is farther than ``r`` from a_s: exactly Algorithm 1.  The default
   ``variant='consistent'`` decides per demonstration instead (a demonstration takes the choice
   most of its cluster samples took), removes a rejected demonstration's whole branch through
   the conflict region until it rejoins the kept demonstrations (``branch_span``), and repeats
   detection on what is kept until no conflict cluster remains.  The literal algorithm leaves the
   rejected choice's samples just outside the small uncertain cluster in the data, and a policy
   cloned from them still averages; see the README's benchmark.

All of it runs on internally normalised data (states onto [-1, 1], actions so that their 99th
percentile magnitude is 1 per axis), so that tau, m, r and bandwidth keep the paper's meaning for
data in metres and m/s, and any positive per-axis rescaling gives the same decisions.
"""

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree
from sklearn.cluster import DBSCAN
from sklearn.neighbors import KernelDensity

from umanip_ros.core import checks
from umanip_ros.core.curation.params import DEFAULTS, VARIANTS
from umanip_ros.core.curation.uncertainty import AleatoricUncertainty
from umanip_ros.core.policy.normalize import Normalizer, check_xy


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
    """One cluster found by DBSCAN, with the decision taken in it."""

    label: int
    pass_index: int
    members: np.ndarray                  # indices into the fitted samples
    n_choices: int
    chosen_action: np.ndarray            # a_s in the caller's action units
    modes: np.ndarray                    # (k, da), caller's units, densest first
    mode_counts: np.ndarray              # (k,)
    removed: int = 0
    rejected_episodes: list = field(default_factory=list)

    @property
    def is_conflict(self):
        return len(self.members) >= 3 and self.n_choices > 1

    def to_dict(self):
        return {
            'label': int(self.label), 'pass': int(self.pass_index), 'size': int(len(self.members)),
            'n_choices': int(self.n_choices), 'conflict': bool(self.is_conflict),
            'chosen_action': self.chosen_action.tolist(), 'modes': self.modes.tolist(),
            'mode_counts': self.mode_counts.astype(int).tolist(), 'removed': int(self.removed),
            'rejected_episodes': [int(e) for e in self.rejected_episodes],
        }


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
    for _ in range(iterations):
        w = np.exp(-((x[:, None, :] - support[None]) ** 2).sum(-1) * inv)
        new = (w @ support) / np.maximum(w.sum(axis=1, keepdims=True), 1e-300)
        done = np.max(np.abs(new - x)) < tol
        x = new
        if done:
            break
    return x


def outside_choice(actions, chosen, r):
    """Step 6 (paper): the actions farther than r from the chosen action a_s."""
    return np.linalg.norm(np.asarray(actions) - chosen, axis=1) > r


def episode_choices(assignment, member_episodes, exit_fraction=1 / 3):
    """The choice of each demonstration in a conflict region: the mode it leaves the region with.

    ``assignment`` and ``member_episodes`` are in time order within each demonstration.  Only
    the last ``exit_fraction`` of a demonstration's samples in the region vote: where routes
    meet and part again (between two obstacles), the way a demonstration came in is the
    previous choice, and the way it goes out is the choice made here.
    """
    choices = {}
    for e in np.unique(member_episodes):
        mine = assignment[member_episodes == e]
        tail = mine[len(mine) - max(1, int(np.ceil(len(mine) * exit_fraction))):]
        choices[int(e)] = int(np.bincount(tail).argmax())
    return choices


def visit_order(labels, episodes):
    """Cluster labels sorted by when the demonstrations reach them (median phase in [0, 1])."""
    phase = np.zeros(len(labels))
    for e in np.unique(episodes):
        rows = np.flatnonzero(episodes == e)
        phase[rows] = np.linspace(0.0, 1.0, len(rows)) if len(rows) > 1 else 0.0
    found = [lab for lab in range(labels.max() + 1) if np.any(labels == lab)]
    return sorted(found, key=lambda lab: (float(np.median(phase[labels == lab])), lab))


def branch_span(in_cluster, agrees, run=5):
    """Positions (in time order) of one rejected demonstration to remove.

    The branch starts where the demonstration last agreed with the kept demonstrations before it
    entered the cluster, and ends where it agrees with them again for ``run`` samples in a row
    after leaving the cluster (the branches have rejoined); if they never rejoin, the rest of
    the demonstration goes.

    Parameters
    ----------
    in_cluster : (T,) bool
        The demonstration's samples that are members of the cluster.
    agrees : (T,) bool
        Whether each sample is close, in state and action, to a kept demonstration.
    """
    pos = np.flatnonzero(in_cluster)
    n = len(in_cluster)
    first, last = int(pos[0]), int(pos[-1])
    start = first
    while start > 0 and not agrees[start - 1]:
        start -= 1
    end = last + 1
    streak = 0
    while end + streak < n:
        if agrees[end + streak]:
            streak += 1
            if streak >= run:
                break
        else:
            end += streak + 1
            streak = 0
    return np.arange(start, min(end, n))


def agreement(states, actions, tree, ref_actions, radius, tol):
    """Whether each sample has kept neighbours within ``radius`` with a mean action within tol.

    ``tree`` is a ``cKDTree`` over the kept samples' states, ``ref_actions`` their actions.
    """
    if tree is None or tree.n == 0:
        return np.zeros(len(states), dtype=bool)
    k = min(8, tree.n)
    dist, idx = tree.query(states, k=k, distance_upper_bound=radius)
    dist, idx = dist.reshape(len(states), k), idx.reshape(len(states), k)
    found = np.isfinite(dist)
    n_found = found.sum(axis=1)
    safe = np.where(found, idx, 0)
    mean = (ref_actions[safe] * found[..., None]).sum(axis=1) / np.maximum(n_found, 1)[:, None]
    return (n_found > 0) & (np.linalg.norm(actions - mean, axis=1) <= tol)


# ----------------------------------------------------------------------------- the estimator

class ConflictResolver:
    """Detect and resolve conflicting demonstrations (scikit-learn style estimator).

    Parameters
    ----------
    tau : float
        Uncertainty threshold (normalised action units squared).
    m : float
        DBSCAN radius as a multiple of eps.
    r : float
        Radius around the chosen action a_s of the kept action choice.
    bandwidth : float
        Gaussian KDE bandwidth in the normalised action space.
    min_samples : int
        DBSCAN's minimum samples, and the smallest cluster / action choice that counts.
    variant : {'consistent', 'paper'}
        ``'paper'`` is exactly Algorithm 1; ``'consistent'`` (default) is described in the module
        docstring.
    max_passes : int
        Most detection passes of the consistent variant.
    rejoin_tol : float or None
        Action distance (normalised) under which a rejected demonstration agrees with the kept
        ones again; default ``3 * r``.
    hidden, mean_steps, variance_steps, batch_size, lr
        Passed to ``AleatoricUncertainty``.
    random_state : int
    progress : callable, optional
        ``progress(label, step, steps, loss, eta_s)`` during training.

    Attributes
    ----------
    uncertainty_ : (N,) float
        First-pass uncertainty of every sample.
    uncertain_ : (N,) bool
        ``uncertainty_ > tau``.
    labels_ : (N,) int
        Cluster of each sample (unique over passes), -1 outside every cluster.
    keep_ : (N,) bool
        The curated data set.
    clusters_ : list of ConflictCluster
    eps_ : float
        Mean nearest-neighbour distance (normalised state units).
    passes_ : list of dict
        Per pass: samples, uncertain, clusters, conflicts, removed.
    state_normalizer_, action_normalizer_ : Normalizer
    """

    def __init__(self, tau=DEFAULTS.tau, m=DEFAULTS.m, r=DEFAULTS.r,
                 bandwidth=DEFAULTS.bandwidth, min_samples=DEFAULTS.min_samples,
                 variant=DEFAULTS.variant, max_passes=DEFAULTS.max_passes, rejoin_tol=None,
                 hidden=(64, 64), mean_steps=DEFAULTS.uncertainty_steps,
                 variance_steps=DEFAULTS.uncertainty_steps, batch_size=512, lr=3e-3,
                 random_state=DEFAULTS.random_state, progress=None):
        self.tau = tau
        self.m = m
        self.r = r
        self.bandwidth = bandwidth
        self.min_samples = min_samples
        self.variant = variant
        self.max_passes = max_passes
        self.rejoin_tol = rejoin_tol
        self.hidden = hidden
        self.mean_steps = mean_steps
        self.variance_steps = variance_steps
        self.batch_size = batch_size
        self.lr = lr
        self.random_state = random_state
        self.progress = progress

    def _check_params(self):
        for name in ('tau', 'm', 'r', 'bandwidth'):
            checks.positive(getattr(self, name), name)
        checks.integer(self.min_samples, 'min_samples')
        checks.one_of(self.variant, 'variant', VARIANTS)

    def fit(self, states, actions, episodes=None):
        """Find the conflicts in (states, actions) and decide what to keep; returns self."""
        self._check_params()
        states, actions, episodes = check_xy(states, actions, episodes)
        self.state_normalizer_ = Normalizer.fit_range(states)
        self.action_normalizer_ = Normalizer.fit_maxabs(actions)
        zs = _quantize(self.state_normalizer_.transform(states))
        za = _quantize(self.action_normalizer_.transform(actions))
        consistent = self.variant == 'consistent' and episodes is not None
        n = len(zs)

        self.eps_ = mean_nn_distance(zs, episodes if consistent else None)
        radius = self.eps_ * self.m
        keep = np.ones(n, dtype=bool)
        labels = np.full(n, -1, dtype=np.int64)
        self.clusters_, self.passes_ = [], []
        passes = self.max_passes if self.variant == 'consistent' else 1
        for p in range(passes):
            idx = np.flatnonzero(keep)
            if len(idx) < self.min_samples:
                break
            estimator = AleatoricUncertainty(
                self.hidden, self.mean_steps, self.variance_steps, self.batch_size, self.lr,
                None if self.random_state is None else self.random_state + p, self.progress)
            u = estimator.fit(zs[idx], za[idx]).uncertainty(zs[idx])
            if p == 0:
                self.uncertainty_ = u
            uncertain = select_uncertain(u, self.tau)
            local = cluster_uncertain(zs[idx], uncertain, radius, self.min_samples)
            removed_before = int(np.sum(~keep))
            conflicts = 0
            # Earlier decisions change later conflicts (which side of the first obstacle decides
            # where the demonstrations arrive at the second), so decide in the order visited.
            order = visit_order(local, episodes[idx]) if consistent else range(local.max() + 1)
            for lab in order:
                members = idx[local == lab]
                cluster = self._decide(len(self.clusters_), p, members, za, zs, keep,
                                       episodes if consistent else None, radius)
                fresh = members[labels[members] == -1]
                labels[fresh] = cluster.label
                self.clusters_.append(cluster)
                conflicts += cluster.is_conflict
            self.passes_.append({'pass': p, 'samples': int(len(idx)),
                                 'uncertain': int(uncertain.sum()),
                                 'clusters': int(local.max() + 1), 'conflicts': int(conflicts),
                                 'removed': int(np.sum(~keep)) - removed_before})
            if conflicts == 0:
                break
        self.uncertain_ = select_uncertain(self.uncertainty_, self.tau)
        self.labels_ = labels
        self.keep_ = keep
        return self

    def _decide(self, label, pass_index, members, za, zs, keep, episodes, radius):
        """Find a cluster's action choices and remove the rejected ones from ``keep``."""
        # A decision taken earlier in this pass may already have removed some members.
        live = members[keep[members]]
        a_n = self.action_normalizer_
        if len(live) < self.min_samples:
            return ConflictCluster(label, pass_index, members, 0, np.full(za.shape[1], np.nan),
                                   np.zeros((0, za.shape[1])), np.zeros(0, dtype=np.int64))
        choices = find_action_choices(za[live], self.bandwidth, self.min_samples,
                                      random_state=self.random_state)
        cluster = ConflictCluster(label, pass_index, members, choices.n_choices,
                                  a_n.inverse(choices.chosen), a_n.inverse(choices.modes),
                                  choices.counts)
        if not cluster.is_conflict:
            return cluster
        members = live
        if episodes is None:
            drop = members[outside_choice(za[members], choices.chosen, self.r)]
        else:
            drop = self._reject_branches(members, cluster, choices, za, zs, keep, episodes,
                                         radius)
        cluster.removed = int(np.sum(keep[drop]))
        keep[drop] = False
        return cluster

    def _reject_branches(self, members, cluster, choices, za, zs, keep, episodes, radius):
        # The conflict region is the cluster dilated by the DBSCAN radius: a demonstration that
        # passes right beside the uncertain samples took part in the same decision.
        kept = np.flatnonzero(keep)
        near = cKDTree(zs[members]).query(zs[kept], k=1, distance_upper_bound=radius)[0]
        region = kept[np.isfinite(near)]
        sq = ((za[region, None, :] - choices.modes[None]) ** 2).sum(-1)
        assignment = np.argmin(sq, axis=1)
        chosen_by = episode_choices(assignment, episodes[region])
        rejected = sorted(e for e, c in chosen_by.items() if c != 0)
        accepted = [e for e, c in chosen_by.items() if c == 0]
        cluster.rejected_episodes = rejected
        ref = keep & np.isin(episodes, accepted)
        tree = cKDTree(zs[ref]) if ref.any() else None
        tol = 3.0 * self.r if self.rejoin_tol is None else self.rejoin_tol
        kept_rows = np.flatnonzero(keep & np.isin(episodes, rejected))
        drop = []
        for e in rejected:
            rows = kept_rows[episodes[kept_rows] == e]
            agrees = agreement(zs[rows], za[rows], tree, za[ref], radius, tol)
            span = branch_span(np.isin(rows, region), agrees)
            drop.append(rows[span])
        return np.concatenate(drop) if drop else np.zeros(0, dtype=np.int64)

    @property
    def conflict_clusters_(self):
        return [c for c in self.clusters_ if c.is_conflict]


def _quantize(z):
    # Rounding far below any meaningful precision makes data that differ only by the float
    # rounding of a per-axis rescale bit-identical, so the scaled and unscaled fits agree exactly.
    return np.round(z, 9)
