"""The demonstration dataset: aligned (state, action) samples split into demonstrations.

This is what the bag reader produces and what the resolver, the policies and the report consume.
It knows nothing of ROS messages; ``bag_reader`` and ``bag_writer`` convert between bags and
datasets.
"""

from dataclasses import dataclass, field

import numpy as np

from umanip_ros.core.data.schema import DEFAULT_ACTION, DEFAULT_STATE
from umanip_ros.core.errors import DataError


@dataclass
class Dataset:
    """Samples of one or more demonstrations.

    Attributes
    ----------
    states : (N, ds) float64
        End-effector state at each command, e.g. (x, y) in metres.
    actions : (N, da) float64
        The commanded velocity, e.g. (vx, vy) in m/s.
    episodes : (N,) int64
        Demonstration index of each sample, 0..n_episodes-1, contiguous and in time order.
    stamps_ns : (N,) int64
        Log time of each command message in its bag.
    state_names, action_names : tuple of str
        Which pose / twist fields the columns are (see ``schema``).
    sources : list of str
        For each demonstration, the bag it came from (empty string when not from a bag).
    """

    states: np.ndarray
    actions: np.ndarray
    episodes: np.ndarray
    stamps_ns: np.ndarray
    state_names: tuple = DEFAULT_STATE
    action_names: tuple = DEFAULT_ACTION
    sources: list = field(default_factory=list)

    def __len__(self):
        return len(self.states)

    @property
    def n_episodes(self):
        return int(self.episodes.max()) + 1 if len(self.episodes) else 0

    def subset(self, mask):
        """The samples where ``mask`` is true (episode numbers unchanged)."""
        mask = np.asarray(mask, dtype=bool)
        return Dataset(self.states[mask], self.actions[mask], self.episodes[mask],
                       self.stamps_ns[mask], self.state_names, self.action_names,
                       list(self.sources))


def concatenate(datasets):
    """One dataset of several (e.g. one per bag), demonstrations renumbered in order.

    Every dataset must have the same state and action fields; ``sources`` follow their
    demonstrations.
    """
    datasets = list(datasets)
    if not datasets:
        raise DataError('concatenate: no datasets')
    first = datasets[0]
    for d in datasets[1:]:
        if (d.state_names, d.action_names) != (first.state_names, first.action_names):
            raise DataError(f'concatenate: fields {d.state_names} / {d.action_names} differ '
                            f'from {first.state_names} / {first.action_names}')
    offsets = np.cumsum([0] + [d.n_episodes for d in datasets[:-1]])
    return Dataset(np.concatenate([d.states for d in datasets]),
                   np.concatenate([d.actions for d in datasets]),
                   np.concatenate([d.episodes + k for d, k in zip(datasets, offsets)]),
                   np.concatenate([d.stamps_ns for d in datasets]), first.state_names,
                   first.action_names, [s for d in datasets for s in d.sources])
