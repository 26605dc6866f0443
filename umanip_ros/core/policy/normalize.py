"""Per-axis affine normalisation shared by the uncertainty estimator, resolver and policies.

The paper's hyperparameters (tau, m, r, bandwidth) are stated in plotted units where positions span
about [-1, 1] and actions about +-0.6.  Mapping every axis onto such a range on its own makes the
defaults work on data in metres and m/s alike, and makes every decision invariant to a positive
rescaling of any single axis.
"""

from dataclasses import dataclass

import numpy as np

from umanip_ros.core.errors import DataError


@dataclass(frozen=True)
class Normalizer:
    """``z = (x - center) / scale`` per axis."""

    center: np.ndarray
    scale: np.ndarray

    @classmethod
    def fit_range(cls, x):
        """Map each axis' [min, max] onto [-1, 1] (used for states)."""
        x = np.asarray(x, dtype=np.float64)
        lo, hi = x.min(axis=0), x.max(axis=0)
        return cls(center=(lo + hi) / 2.0, scale=_safe((hi - lo) / 2.0))

    @classmethod
    def fit_maxabs(cls, x, quantile=0.99):
        """Scale each axis so that its ``quantile`` of ``|x|`` is 1, keeping 0 at 0 (actions).

        Zero stays zero so that "not moving" keeps its meaning; a high quantile rather than the
        maximum keeps a single teleoperation spike from shrinking the whole axis.
        """
        x = np.asarray(x, dtype=np.float64)
        s = np.quantile(np.abs(x), quantile, axis=0)
        return cls(center=np.zeros(x.shape[1]), scale=_safe(s))

    def transform(self, x):
        return (np.asarray(x, dtype=np.float64) - self.center) / self.scale

    def inverse(self, z):
        return np.asarray(z, dtype=np.float64) * self.scale + self.center

    def to_dict(self):
        return {'center': self.center.tolist(), 'scale': self.scale.tolist()}

    @classmethod
    def from_dict(cls, d):
        return cls(center=np.asarray(d['center'], dtype=np.float64),
                   scale=np.asarray(d['scale'], dtype=np.float64))


def _safe(scale):
    # A constant axis carries no information; scale 1 keeps it constant instead of dividing by 0.
    scale = np.asarray(scale, dtype=np.float64).copy()
    scale[~(scale > 1e-12)] = 1.0
    return scale


def check_xy(states, actions, episodes=None):
    """Validate estimator inputs and return them as float64 arrays (and episodes as int64)."""
    states = np.asarray(states, dtype=np.float64)
    actions = np.asarray(actions, dtype=np.float64)
    if states.ndim != 2 or actions.ndim != 2:
        raise DataError(f'states and actions must be 2-D (N, d) arrays, got shapes '
                        f'{states.shape} and {actions.shape}')
    if len(states) != len(actions):
        raise DataError(f'states has {len(states)} rows but actions has {len(actions)}')
    if len(states) == 0:
        raise DataError('no samples: states and actions are empty')
    for name, arr in (('states', states), ('actions', actions)):
        if not np.all(np.isfinite(arr)):
            bad = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
            raise DataError(f'{name} holds NaN or inf (first at row {bad})')
    if episodes is not None:
        episodes = np.asarray(episodes)
        if episodes.shape != (len(states),):
            raise DataError(f'episodes must have shape ({len(states)},), got {episodes.shape}')
        episodes = episodes.astype(np.int64)
    return states, actions, episodes
