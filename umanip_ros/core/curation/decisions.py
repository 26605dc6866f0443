"""Demonstration-level decisions of the default ``variant='consistent'`` (no torch).

Algorithm 1 removes, inside an uncertain cluster, the samples whose action is far from the
densest one.  On teleoperation data that leaves the rejected choice's samples just outside the
small cluster, and a policy cloned from them still averages.  The default variant decides per
demonstration instead, with the functions here:

1. the *conflict region* is the cluster dilated by the DBSCAN radius (:func:`region_of`);
   clusters whose regions overlap are one decision (:func:`merge_overlapping`);
2. every demonstration in the region takes the action choice it leaves the region with
   (:func:`exit_choices`); one that passes just outside the region takes the choice whose branch
   its path follows (:func:`follower_choices`);
3. the choice most demonstrations took is kept (the caller votes);
4. the *backbone* -- every demonstration no decision rejected -- is kept whole; of a rejected
   demonstration the samples that agree with the backbone stay (the part before it chose
   differently, the part after its branch rejoined), and so do those far from every backbone
   sample, which conflict with nothing that is kept (:func:`sweep`).  What goes is the rejected
   branch where it runs beside the backbone in another direction.

Rows are expected grouped by demonstration and in time order within each one (the resolver
sorts them so); every function is vectorised over samples, so that a million samples in a
thousand demonstrations cost seconds.
"""

import numpy as np


def _kdtree(points):
    """scipy's ``cKDTree`` over ``points``; scipy is imported on first use, so that a process
    that only reads a fitted resolver never imports it."""
    from scipy.spatial import cKDTree
    return cKDTree(points)


def positions(episodes):
    """Per row: its index within its demonstration, and that demonstration's length.

    ``episodes`` must be grouped (each demonstration's rows contiguous).
    """
    episodes = np.asarray(episodes)
    n = len(episodes)
    if n == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    starts = np.flatnonzero(np.r_[True, episodes[1:] != episodes[:-1]])
    lengths = np.diff(np.r_[starts, n])
    first = np.repeat(starts, lengths)
    return np.arange(n) - first, np.repeat(lengths, lengths)


def exit_choices(assignment, episodes, exit_fraction=1 / 3):
    """The choice of each demonstration in a conflict region: the one it leaves the region with.

    ``assignment`` is the action choice of each region sample, ``episodes`` its demonstration,
    both grouped by demonstration in time order.  Only the last ``exit_fraction`` of a
    demonstration's samples in the region vote: where routes meet and part again (between two
    obstacles), the way a demonstration came in is the previous choice, and the way it goes out
    is the choice made here.  Ties go to the lower (denser) choice.  Returns
    ``{episode: choice}``.
    """
    assignment = np.asarray(assignment, dtype=np.int64)
    episodes = np.asarray(episodes)
    if len(assignment) == 0:
        return {}
    index, length = positions(episodes)
    tail = index >= length - np.maximum(1, np.ceil(length * exit_fraction).astype(np.int64))
    ids, inverse = np.unique(episodes, return_inverse=True)
    k = int(assignment.max()) + 1
    votes = np.bincount(inverse[tail] * k + assignment[tail],
                        minlength=len(ids) * k).reshape(len(ids), k)
    return {int(e): int(c) for e, c in zip(ids, votes.argmax(axis=1))}


def visit_order(labels, episodes):
    """Cluster labels sorted by when the demonstrations reach them (median phase in [0, 1])."""
    index, length = positions(episodes)
    phase = index / np.maximum(length - 1, 1)
    found = [lab for lab in range(int(labels.max()) + 1) if np.any(labels == lab)]
    return sorted(found, key=lambda lab: (float(np.median(phase[labels == lab])), lab))


def merge_overlapping(states, labels, distance):
    """Relabel clusters that come within ``distance`` of each other as one (labels 0..k-1).

    With ``distance`` twice the DBSCAN radius, two clusters whose conflict regions overlap
    become one: the demonstrations that pass there take one decision, not two.
    """
    found = [lab for lab in range(int(labels.max()) + 1) if np.any(labels == lab)]
    parent = {lab: lab for lab in found}

    def root(lab):
        while parent[lab] != lab:
            lab = parent[lab]
        return lab
    trees = {lab: _kdtree(states[labels == lab]) for lab in found}
    for i, a in enumerate(found):
        for b in found[i + 1:]:
            d, _ = trees[b].query(states[labels == a], k=1, distance_upper_bound=distance)
            if np.isfinite(d).any():
                parent[root(b)] = root(a)
    roots = sorted({root(lab) for lab in found})
    out = np.full(len(labels), -1, dtype=np.int64)
    for lab in found:
        out[labels == lab] = roots.index(root(lab))
    return out


def region_of(states, members, candidates, radius):
    """The candidates (row indices) within ``radius`` of a cluster's members."""
    lo = states[members].min(axis=0) - radius
    hi = states[members].max(axis=0) + radius
    box = candidates[np.all((states[candidates] >= lo) & (states[candidates] <= hi), axis=1)]
    if len(box) == 0:
        return box
    d, _ = _kdtree(states[members]).query(states[box], k=1, distance_upper_bound=radius)
    return box[np.isfinite(d)]


def agreement(states, actions, tree, ref_actions, radius, tol):
    """Whether each sample has reference neighbours within ``radius`` whose mean action is
    within ``tol`` of its own.

    ``tree`` is a ``cKDTree`` over the reference samples' states (or None: nothing agrees),
    ``ref_actions`` their actions.
    """
    if tree is None or tree.n == 0 or len(states) == 0:
        return np.zeros(len(states), dtype=bool)
    k = min(8, tree.n)
    dist, idx = tree.query(states, k=k, distance_upper_bound=radius)
    dist, idx = dist.reshape(len(states), k), idx.reshape(len(states), k)
    found = np.isfinite(dist)
    n_found = found.sum(axis=1)
    safe = np.where(found, idx, 0)
    mean = (ref_actions[safe] * found[..., None]).sum(axis=1) / np.maximum(n_found, 1)[:, None]
    return (n_found > 0) & (np.linalg.norm(actions - mean, axis=1) <= tol)


def longest_runs(flags, episodes):
    """The longest run of consecutive true ``flags`` of each demonstration: ``{episode: n}``.

    Rows grouped by demonstration in time order.
    """
    flags = np.asarray(flags, dtype=bool)
    episodes = np.asarray(episodes)
    if len(flags) == 0:
        return {}
    new_run = np.r_[True, (flags[1:] != flags[:-1]) | (episodes[1:] != episodes[:-1])]
    run_id = np.cumsum(new_run) - 1
    run_len = np.bincount(run_id)
    run_start = np.flatnonzero(new_run)
    ids, inverse = np.unique(episodes[run_start], return_inverse=True)
    best = np.zeros(len(ids), dtype=np.int64)
    np.maximum.at(best, inverse, np.where(flags[run_start], run_len, 0))
    return {int(e): int(n) for e, n in zip(ids, best)}


def follower_choices(states, actions, episodes, keep, taken, radius, tol, run=5):
    """The choice of demonstrations that pass a conflict outside its region.

    A demonstration that starts or passes a little farther from the uncertain samples than the
    region reaches makes a choice all the same: it takes the choice whose branch its path runs
    along (near that choice's samples with the same action, and not agreeing with the other
    choices', for ``run`` samples in a row).  ``taken`` holds the choices of the demonstrations
    in the region; returns ``{episode: choice}`` for the others that follow one.
    """
    found = {}
    while True:
        owner = {**taken, **found}
        kept = np.flatnonzero(keep)
        mine_of = {c: kept[np.isin(episodes[kept], [e for e, k in owner.items() if k == c])]
                   for c in sorted(set(owner.values()))}
        candidates = kept[~np.isin(episodes[kept], list(owner))]
        if len(candidates) == 0:
            return found
        runs = {}
        for c, mine in mine_of.items():
            rest = np.concatenate([m for k, m in mine_of.items() if k != c] or
                                  [np.zeros(0, dtype=np.int64)])
            rest_tree = _kdtree(states[rest]) if len(rest) else None
            # The branch of choice c: where its demonstrations do not agree with the others'.
            branch = mine[~agreement(states[mine], actions[mine], rest_tree, actions[rest],
                                     radius, tol)]
            if len(branch) == 0:
                continue
            on = agreement(states[candidates], actions[candidates], _kdtree(states[branch]),
                           actions[branch], radius, tol) & \
                ~agreement(states[candidates], actions[candidates], rest_tree, actions[rest],
                           radius, tol)
            for e, n in longest_runs(on, episodes[candidates]).items():
                if n >= run and n > runs.get(e, (0, None))[0]:
                    runs[e] = (n, c)
        new = {e: c for e, (n, c) in runs.items()}
        if not new:
            return found
        found.update(new)


def sweep(states, actions, episodes, keep, rejected, radius, tol, far=None):
    """Keep the backbone and what does not conflict with it; returns the rows it removed.

    The backbone is every demonstration not in ``rejected``: it is kept whole.  Of a rejected
    demonstration the samples that agree with the backbone stay, and so do those farther than
    ``far[episode]`` from every backbone sample (``far``: a mapping; a demonstration not in it
    keeps only what agrees).  Deciding against the backbone as a whole, not against the
    demonstrations accepted at one conflict, keeps two decisions from contradicting each other:
    a branch that rejoined demonstrations rejected later does not survive through them.
    """
    backbone = ~np.isin(episodes, list(rejected))
    candidates = np.flatnonzero(keep & ~backbone)
    if len(candidates) == 0:
        return candidates
    tree = _kdtree(states[backbone]) if backbone.any() else None
    fine = agreement(states[candidates], actions[candidates], tree, actions[backbone], radius,
                     tol)
    if far and tree is not None:
        limit = np.array([far.get(int(e), np.inf) for e in episodes[candidates]])
        finite = np.isfinite(limit)
        if finite.any():
            bound = float(limit[finite].max())
            d = tree.query(states[candidates], k=1, distance_upper_bound=bound)[0]
            fine |= finite & (d > limit)
    drop = candidates[~fine]
    keep[drop] = False
    return drop
