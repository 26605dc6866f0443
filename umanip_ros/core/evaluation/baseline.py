"""The demonstration-level baseline the curation is measured against: keep one group of paths.

A user could skip the uncertainty altogether: compare whole demonstrations, group the ones that
took the same way, and keep the biggest group.  This does it in the simplest form that works:
every demonstration's path is resampled to ``points`` points equally spaced by arc length, the
paths are clustered by their Euclidean distance (average linkage, cut at ``cut`` of the largest
distance between two paths), and the demonstrations of the biggest cluster are kept whole.  It
throws away whole demonstrations, also the parts they share with the kept ones, and where
choices follow one another the biggest group of identical paths can be small.
"""

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import pdist


def resample_path(path, points=40):
    """``points`` points equally spaced by arc length along ``path`` (T, d)."""
    path = np.asarray(path, dtype=np.float64)
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))]
    if arc[-1] == 0:
        return np.repeat(path[:1], points, axis=0)
    at = np.linspace(0.0, arc[-1], points)
    return np.stack([np.interp(at, arc, path[:, k]) for k in range(path.shape[1])], axis=1)


def demonstration_baseline(states, episodes, points=40, cut=1 / 3):
    """The keep mask of the baseline: the samples of the biggest cluster of whole paths."""
    episodes = np.asarray(episodes)
    ids = np.unique(episodes)
    if len(ids) < 2:
        return np.ones(len(episodes), dtype=bool)
    paths = np.stack([resample_path(states[episodes == e], points).ravel() for e in ids])
    distances = pdist(paths)
    if distances.max() == 0:
        return np.ones(len(episodes), dtype=bool)
    groups = fcluster(linkage(distances, 'average'), t=distances.max() * cut,
                      criterion='distance')
    biggest = np.bincount(groups).argmax()
    return np.isin(episodes, ids[groups == biggest])
