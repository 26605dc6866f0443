"""What a fitted resolver tells the teacher: conflicts, their verdicts, and coverage hints.

The coach (:mod:`.coach`) fits a :class:`~.resolver.ConflictResolver` on a session after every
demonstration and turns its clusters into :class:`Feedback`, for the log, the ``~/status`` topic
(:meth:`Feedback.to_dict`), the RViz markers (:mod:`.markers`) and the picture
(:func:`.plots.plot_feedback`).

**Conflicts.**  Every cluster where the demonstrations took different action choices (those the
default variant decided per demonstration, and every resolved or unresolved one) is a
:class:`Conflict`: where it is (the centre, the extent and the DBSCAN radius, in state units),
its action choices with the demonstrations that took each and how many of them voted, the choice
that is kept, and the demonstrations that would lose a branch there.  Its **verdict**:

- ``tie``: two or more choices have the most votes ("4 against 4: one more demonstration
  decides"); the resolver keeps, for now, the one whose demonstrations hold the most samples;
- ``weak majority``: the kept choice leads the runner-up by at most ``weak_share`` of the
  voting demonstrations, or by one: that few more demonstrations the other way tie it, so the
  decision is the teacher's accident rather than their preference;
- ``clear majority`` otherwise; ``decided by samples`` in the paper variant, which does not
  count demonstrations.

"No conflict" is a session without any.

**Coverage hints.**  Where the curated data are thin, a policy learnt from them is unsure, and
the teacher can fix that at once.  Coverage is counted in the resolver's normalised state space
at its DBSCAN radius ``eps * m`` (the resolution at which the curation itself tells
demonstrations apart): a point is covered by the demonstrations that have a *kept* sample within
the radius.  Two kinds of hint, each a place covered by fewer than ``min_cover``
demonstrations:

- ``start``: a cell of the start region, the box spanned by the demonstrations' first states
  cut into cells of one radius ("demonstrate from here");
- ``route``: a stretch of the kept route, i.e. of the demonstrations no decision rejected (the
  backbone), outside the start region ("demonstrate along the kept route from A to B").

The hints come least covered first, at most ``max_hints`` of each kind.
"""

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from umanip_ros.core.curation.resolver import RESOLVED, UNRESOLVED
from umanip_ros.core.data.schema import bag_name

TIE, WEAK, CLEAR, BY_SAMPLES = 'tie', 'weak majority', 'clear majority', 'decided by samples'
START, ROUTE = 'start', 'route'
#: Cells of the start region at most (the cell side grows beyond it).
MAX_CELLS = 400
#: Points of a backbone demonstration whose coverage is counted at most.
ROUTE_POINTS = 200
#: Samples of a cluster, or uncertain samples, kept for drawing at most.
DRAW_POINTS = 600
POSITION = ('x', 'y', 'z')
LINEAR = ('vx', 'vy', 'vz')


@dataclass
class Choice:
    """One action choice of a conflict."""

    index: int                       # the mode, as in ConflictCluster.modes
    action: dict                     # action field -> value (action units)
    demonstrations: list             # names of the demonstrations that took it
    votes: int                       # of those, the ones that voted (not rejected before)
    kept: bool
    direction: np.ndarray = field(default=None, repr=False)   # (3,) in the pose frame

    @property
    def way(self):
        """A name that stays with the choice from update to update (mode indices do not):
        'the way of' its first demonstration."""
        return f'the way of {self.demonstrations[0]}' if self.demonstrations else \
            f'choice {self.index}'

    def to_dict(self):
        return {'choice': self.index, 'way': self.way, 'action': self.action,
                'votes': self.votes, 'demonstrations': self.demonstrations, 'kept': self.kept}


@dataclass
class Conflict:
    """A place where the demonstrations disagree, and what the curation decides there."""

    label: int
    pass_index: int
    status: str
    reason: str
    center: dict
    extent: dict                     # field -> [low, high] of the cluster's samples
    choices: list
    kept_choice: int
    verdict: str
    lead: int
    voters: int
    votes: list                      # per mode, as ConflictCluster.votes (None: by samples)
    tie: bool
    rejected_episodes: list          # demonstration indices that would lose a branch here
    loses_branch: list               # their names
    removed: int
    advice: str
    xyz: np.ndarray = field(default=None, repr=False)
    members_xyz: np.ndarray = field(default=None, repr=False)

    def to_dict(self):
        return {'label': self.label, 'pass': self.pass_index, 'status': self.status,
                'reason': self.reason, 'where': self.center, 'extent': self.extent,
                'choices': [c.to_dict() for c in self.choices],
                'kept_choice': self.kept_choice, 'verdict': self.verdict, 'lead': self.lead,
                'voters': self.voters, 'votes': self.votes, 'tie': self.tie,
                'rejected_episodes': self.rejected_episodes, 'loses_branch': self.loses_branch,
                'removed': self.removed, 'advice': self.advice}

    def line(self):
        """One log line: where, the choices with their demonstrations, the decision."""
        parts = []
        for c in self.choices:
            who = ', '.join(c.demonstrations) or f'{c.votes} sample(s)'
            parts.append(f'{c.way} ({_fmt(c.action)}): {who}' + (' [kept]' if c.kept else ''))
        line = (f'conflict at {_fmt(self.center)} ({self.status}): ' + '; '.join(parts)
                + f'. {self.advice}')
        if self.loses_branch:
            line += f'; would lose a branch: {", ".join(self.loses_branch)}'
        return line


@dataclass
class Hint:
    """A place the curated data cover thinly: "demonstrate from here"."""

    kind: str                        # START or ROUTE
    where: dict                      # the cell's centre, or the stretch's middle
    covered_by: int                  # demonstrations with a kept sample within the radius
    demonstrations: list             # their names
    text: str
    path: list = None                # ROUTE: the stretch, [{field: value}, ...]
    xyz: np.ndarray = field(default=None, repr=False)       # (k, 3): cell centre / stretch

    def to_dict(self):
        out = {'kind': self.kind, 'where': self.where, 'covered_by': self.covered_by,
               'demonstrations': self.demonstrations, 'text': self.text}
        if self.path is not None:
            out['path'] = self.path
        return out


@dataclass
class Feedback:
    """What the coach says after one update (see the module docstring)."""

    demonstrations: int
    samples: int
    bags: list
    conflicts: list = field(default_factory=list)
    hints: list = field(default_factory=list)
    rejected: list = field(default_factory=list)
    tau: float = None
    noise_floor: float = None
    radius: dict = None
    fit: str = ''
    fit_s: float = 0.0
    skipped: dict = field(default_factory=dict)
    update: int = 0
    session_dir: str = ''
    picture: str = None
    uncertain_xyz: np.ndarray = field(default=None, repr=False)
    radius_m: float = 0.0            # the radius in metres in the pose frame (for drawing)

    @property
    def confirmed(self):
        """A fit from scratch: the report the curator gives on the same bags."""
        return self.fit == 'from scratch'

    def summary(self):
        """The one-line summary for the log."""
        if not self.demonstrations:
            line = f'waiting for demonstrations in {self.session_dir}'
        else:
            line = f'{self.demonstrations} demonstration(s), {self.samples} samples: '
            if not self.conflicts:
                line += 'no conflict'
            else:
                line += f'{len(self.conflicts)} conflict(s): ' + '; '.join(
                    f'at {_fmt(c.center)} {c.advice}' for c in self.conflicts)
            if self.hints:
                line += f'; {len(self.hints)} coverage hint(s)'
        if self.skipped:
            line += f'; {len(self.skipped)} unreadable bag(s) skipped'
        return line

    def lines(self):
        """The summary, then a line per conflict and per hint."""
        return [self.summary(), *(c.line() for c in self.conflicts),
                *(h.text for h in self.hints)]

    def to_dict(self):
        """The ``~/status`` JSON."""
        return {'update': self.update, 'session_dir': self.session_dir,
                'demonstrations': self.demonstrations, 'samples': self.samples,
                'bags': self.bags, 'fit': self.fit, 'confirmed': self.confirmed,
                'fit_s': round(float(self.fit_s), 3),
                'conflicts': [c.to_dict() for c in self.conflicts],
                'no_conflict': not self.conflicts,
                'coverage': [h.to_dict() for h in self.hints],
                'would_lose_a_branch': self.rejected,
                'tau': self.tau, 'noise_floor': self.noise_floor, 'radius': self.radius,
                'skipped': [{'bag': str(b), 'error': e} for b, e in sorted(self.skipped.items())],
                'picture': self.picture, 'summary': self.summary()}


# ----------------------------------------------------------------------------- building it

def demonstration_names(sources):
    """A name per demonstration: its bag's, with ``#k`` when a bag holds several."""
    names = [bag_name(s) if s else f'demonstration {i}' for i, s in enumerate(sources)]
    counts = {n: names.count(n) for n in names}
    seen = {}
    out = []
    for n in names:
        seen[n] = seen.get(n, 0) + 1
        out.append(f'{n}#{seen[n]}' if counts[n] > 1 else n)
    return out


def verdict(votes, tie, weak_share):
    """``(verdict, lead, voters)`` of a decision by ``votes`` (demonstrations per choice)."""
    ranked = sorted((int(v) for v in votes if v > 0), reverse=True) or [0]
    voters = sum(ranked)
    lead = ranked[0] - (ranked[1] if len(ranked) > 1 else 0)
    if tie:
        return TIE, lead, voters
    if lead <= max(1.0, weak_share * voters):
        return WEAK, lead, voters
    return CLEAR, lead, voters


def build_feedback(resolver, dataset, positions=None, min_cover=3, weak_share=0.2, max_hints=5,
                   **fields):
    """The :class:`Feedback` of a fitted resolver on ``dataset`` (its states and actions).

    ``positions`` (N, 3) are the samples' (x, y, z) in the pose frame, for the markers (default:
    the state's x, y, z fields, zero where it has none); ``fields`` go to :class:`Feedback`.
    """
    names = demonstration_names(dataset.sources or [''] * dataset.n_episodes)
    place = _Placer(dataset, positions)
    radius = resolver.eps_ * resolver.m
    scale = resolver.state_normalizer_.scale
    conflicts = [_conflict(c, resolver, dataset, names, place, weak_share)
                 for c in resolver.clusters_
                 if c.status in (RESOLVED, UNRESOLVED) or c.votes is not None]
    hints = coverage_hints(resolver, dataset, names, place, min_cover, max_hints)
    uncertain = np.flatnonzero(resolver.uncertain_)
    return Feedback(
        demonstrations=dataset.n_episodes, samples=len(dataset),
        bags=sorted({bag_name(s) for s in dataset.sources if s}), conflicts=conflicts,
        hints=hints, rejected=[names[e] for e in sorted(resolver.rejected_)],
        tau=float(resolver.tau_), noise_floor=float(resolver.noise_floor_),
        radius=_named(dataset.state_names, radius * scale),
        uncertain_xyz=place.rows(_thin(uncertain, DRAW_POINTS)),
        radius_m=place.metres(radius * scale), **fields)


def _conflict(c, resolver, dataset, names, place, weak_share):
    an = dataset.action_names
    members = dataset.states[c.members]
    if c.votes is None:
        # The paper variant: choices by samples, no demonstrations.
        choices = [Choice(k, _named(an, c.modes[k]), [], int(c.mode_counts[k]), k == 0,
                          place.direction(an, c.modes[k])) for k in range(len(c.modes))]
        kept, name, lead, voters = 0, BY_SAMPLES, 0, 0
        advice = (f'{len(choices)} action choices: the densest is kept'
                  + (f', {c.removed} samples removed' if c.removed else ''))
    else:
        takers = {}
        for e, k in sorted(c.choice_of.items()):
            takers.setdefault(int(k), []).append(names[e])
        shown = sorted(set(takers) | set(np.flatnonzero(c.votes).tolist()))
        kept = int(c.kept_choice)
        choices = [Choice(k, _named(an, c.modes[k]), takers.get(k, []), int(c.votes[k]),
                          k == kept, place.direction(an, c.modes[k])) for k in shown]
        name, lead, voters = verdict(c.votes, c.tie, weak_share)
        advice = _advice(name, c.votes, {ch.index: ch.way for ch in choices}, kept, lead)
    return Conflict(
        label=int(c.label), pass_index=int(c.pass_index), status=c.status, reason=c.reason,
        center=_named(dataset.state_names, c.center),
        extent={n: [round(float(lo), 4), round(float(hi), 4)] for n, lo, hi in
                zip(dataset.state_names, members.min(axis=0), members.max(axis=0))},
        choices=choices, kept_choice=kept, verdict=name, lead=int(lead), voters=int(voters),
        votes=None if c.votes is None else [int(v) for v in c.votes], tie=bool(c.tie),
        rejected_episodes=[int(e) for e in c.rejected_episodes],
        loses_branch=[names[e] for e in c.rejected_episodes], removed=int(c.removed),
        advice=advice, xyz=place.points(c.center[None])[0],
        members_xyz=place.rows(_thin(c.members, DRAW_POINTS)))


def _advice(name, votes, ways, kept, lead):
    ranked = sorted((int(v) for v in votes if v > 0), reverse=True)
    against = ' against '.join(str(v) for v in ranked)
    if name == TIE:
        return (f'{against}: a tie, one more demonstration decides (for now {ways[kept]} is '
                'kept: its demonstrations hold the most samples)')
    if name == WEAK:
        order = np.argsort(-np.asarray(votes), kind='stable')
        runner = int(next((k for k in order if k != kept), order[-1]))
        return (f'{against}: a weak majority for {ways[kept]}; {lead} more demonstration(s) '
                f'{ways.get(runner, f"of choice {runner}")} would tie it')
    return f'{against}: a clear majority, {ways[kept]} is kept'


def coverage_hints(resolver, dataset, names, place, min_cover=3, max_hints=5):
    """The start-region cells and kept-route stretches covered by fewer than ``min_cover``
    demonstrations (module docstring), least covered first, ``max_hints`` of each kind."""
    z = resolver.state_normalizer_.transform(dataset.states)
    radius = resolver.eps_ * resolver.m
    kept = np.flatnonzero(resolver.keep_)
    if radius <= 0 or not len(kept) or max_hints == 0:
        return []
    tree = cKDTree(z[kept])
    episodes = dataset.episodes

    def covering(points):
        return [sorted(set(episodes[kept[i]].tolist())) for i in
                tree.query_ball_point(points, radius)]

    cover = _Coverage(resolver, dataset, names, place, z, radius, covering, min_cover)
    starts = np.flatnonzero(np.r_[True, episodes[1:] != episodes[:-1]])
    return cover.start(z[starts])[:max_hints] + cover.route(starts)[:max_hints]


@dataclass
class _Coverage:
    resolver: object
    dataset: object
    names: list
    place: object
    z: np.ndarray
    radius: float
    covering: object
    min_cover: int

    def _named(self, z):
        return _named(self.dataset.state_names, self.resolver.state_normalizer_.inverse(z))

    def start(self, firsts):
        """One hint per connected group of thin cells, at its least covered cell."""
        centres, shape = _cells(firsts, self.radius)
        who = self.covering(centres)
        thin = {i for i, w in enumerate(who) if len(w) < self.min_cover}
        hints = []
        while thin:
            group, todo = set(), [thin.pop()]
            while todo:   # the cells around each thin cell, diagonals included
                i = todo.pop()
                group.add(i)
                idx = np.array(np.unravel_index(i, shape))
                for step in np.ndindex(*(3,) * len(shape)):
                    j = idx + np.array(step) - 1
                    if np.all((j >= 0) & (j < shape)):
                        k = int(np.ravel_multi_index(tuple(j), shape))
                        if k in thin:
                            thin.discard(k)
                            todo.append(k)
            best = min(sorted(group), key=lambda i: len(who[i]))
            where = self._named(centres[best])
            n = len(who[best])
            hints.append(Hint(
                START, where, n, [self.names[e] for e in who[best]],
                f'demonstrate from here: start near {_fmt(where)} ({n} demonstration(s) '
                f'within the radius, fewer than {self.min_cover}; {len(group)} thin cell(s) '
                'of the start region around it)',
                xyz=self.place.points(self.resolver.state_normalizer_.inverse(
                    centres[sorted(group)]))))
        return sorted(hints, key=lambda h: h.covered_by)

    def route(self, starts):
        """Stretches of the backbone at least one radius long, outside the start region."""
        z, radius, episodes = self.z, self.radius, self.dataset.episodes
        start_tree = cKDTree(z[starts])
        stretches = []
        for e in sorted(set(np.unique(episodes).tolist()) - set(self.resolver.rejected_)):
            rows = np.flatnonzero(episodes == e)
            rows = rows[::max(1, len(rows) // ROUTE_POINTS)]
            rows = rows[start_tree.query(z[rows], k=1)[0] > radius]
            if not len(rows):
                continue
            who = self.covering(z[rows])
            thin = np.array([len(w) < self.min_cover for w in who])
            edges = np.flatnonzero(np.diff(np.r_[0, thin.astype(np.int8), 0]))
            for a, b in zip(edges[::2], edges[1::2]):
                length = float(np.sum(np.linalg.norm(np.diff(z[rows[a:b]], axis=0), axis=1)))
                if length >= radius:
                    stretches.append((min(len(w) for w in who[a:b]), -length, rows[a:b],
                                      sorted(set().union(*map(set, who[a:b])))))
        hints, taken = [], []
        for n, _, rows, who in sorted(stretches, key=lambda s: (s[0], s[1])):
            # Backbone demonstrations run together: a stretch beside one taken is the same.
            if any(cKDTree(z[t]).query(z[rows], k=1)[0].min() <= radius for t in taken):
                continue
            taken.append(rows)
            ds = self.dataset
            path = [_named(ds.state_names, s) for s in ds.states[_thin(rows, 20)]]
            hints.append(Hint(
                ROUTE, _named(ds.state_names, ds.states[rows[len(rows) // 2]]), n,
                [self.names[e] for e in who],
                f'demonstrate along the kept route from {_fmt(path[0])} to {_fmt(path[-1])}: '
                f'{n} demonstration(s) cover it, fewer than {self.min_cover}', path=path,
                xyz=self.place.rows(_thin(rows, 50))))
        return hints


def _cells(points, radius):
    """Centres of the cells, about one radius wide, of the box spanned by ``points``, and the
    grid's shape."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    side = radius
    while True:
        n = np.maximum(1, np.ceil((hi - lo) / side - 1e-9)).astype(int)
        if np.prod(n) <= MAX_CELLS:
            break
        side *= 1.25
    axes = [lo[d] + (np.arange(n[d]) + 0.5) * (hi[d] - lo[d]) / n[d] for d in range(len(lo))]
    grid = np.stack(np.meshgrid(*axes, indexing='ij'), axis=-1).reshape(-1, len(lo))
    return grid, tuple(int(k) for k in n)


class _Placer:
    """Positions in the pose frame, for markers: a state's x, y, z fields, the rest from the
    nearest sample (a 2-D state lies at its samples' height)."""

    def __init__(self, dataset, positions):
        names = dataset.state_names
        self.states = dataset.states
        if positions is None:
            positions = np.zeros((len(self.states), 3))
            for i, f in enumerate(POSITION):
                if f in names:
                    positions[:, i] = self.states[:, names.index(f)]
        self.positions = np.asarray(positions, dtype=np.float64)
        self.columns = [(i, names.index(f)) for i, f in enumerate(POSITION) if f in names]
        self._tree = None

    def rows(self, rows):
        return self.positions[rows]

    def points(self, states):
        if self._tree is None:
            self._tree = cKDTree(self.states)
        out = self.positions[self._tree.query(states, k=1)[1]].copy()
        for i, j in self.columns:
            out[:, i] = states[:, j]
        return out

    def metres(self, radius):
        """A state radius (per field) in metres: the mean over the position fields."""
        sizes = [radius[j] for _, j in self.columns]
        return float(np.mean(sizes)) if sizes else 0.0

    @staticmethod
    def direction(action_names, action):
        """The linear part of an action as a unit vector in the pose frame (zeros if none)."""
        v = np.array([action[action_names.index(f)] if f in action_names else 0.0
                      for f in LINEAR])
        n = np.linalg.norm(v)
        return v / n if n > 0 else v


def _thin(rows, at_most):
    rows = np.asarray(rows)
    return rows[::max(1, -(-len(rows) // at_most))] if len(rows) else rows


def _named(names, values):
    return {n: round(float(v), 4) for n, v in zip(names, values)}


def _fmt(named):
    return ', '.join(f'{k} {v:.3f}' for k, v in named.items())


# ----------------------------------------------------------------------------- agreement

def disagreements(conflicts, clusters):
    """How a coach's conflicts differ from a curation report's clusters (empty: they agree).

    ``conflicts`` are :meth:`Conflict.to_dict` (the ``~/status`` list), ``clusters`` are
    ``ConflictCluster.to_dict`` (``report.json``, the curator's reply).  Compared, in order:
    the status, the votes (how many demonstrations took each choice, and how many the kept
    one), a tie, and the demonstrations that lose a branch.  Mode indices are not compared: two
    fits may find the same choices in another order of density.
    """
    def key(c):
        votes = c['votes']
        if votes is None:
            return c['status'], None, None, False, list(c['rejected_episodes'])
        return (c['status'], sorted((v for v in votes if v), reverse=True),
                votes[c['kept_choice']], bool(c['tie']), list(c['rejected_episodes']))

    theirs = [key(c) for c in clusters
              if c['status'] in (RESOLVED, UNRESOLVED) or c.get('votes') is not None]
    mine = [key(c) for c in conflicts]
    if len(mine) != len(theirs):
        return [f'{len(mine)} conflict(s) against {len(theirs)} in the report']
    return [f'conflict {i}: {a} against {b}' for i, (a, b) in enumerate(zip(mine, theirs))
            if a != b]


def coach_entry(status, clusters):
    """What ``results.json`` keeps of the coach's last ``~/status``, beside the curator's
    ``clusters`` on the same bags: its summary, conflicts, hints, and whether the two agree
    (:func:`disagreements`)."""
    differ = disagreements(status.get('conflicts', []), clusters)
    keys = ('bags', 'demonstrations', 'fit', 'confirmed', 'summary', 'conflicts', 'coverage',
            'would_lose_a_branch', 'skipped')
    return {**{k: status.get(k) for k in keys}, 'agrees_with_curator': not differ,
            'disagreements': differ}
