"""Demonstrations at a fixed frame rate, cut into the episodes a learning tool reads.

Machine-learning datasets (LeRobot, robomimic) hold frames at a fixed rate; a demonstration
holds one sample per command, at the relay's irregular times.  :func:`episodes` resamples each
demonstration: frame ``k`` lies ``k / fps`` s after its first sample; its action is the command
in force then (the latest at or before it: the robot executes a command until the next one
comes), its state the pose linearly interpolated at that time, and it is kept when that command
is.  A frame whose command in force is older than ``hold_s`` has no command (the relay repeats
its command at 100 Hz, so a longer silence is a hole: a branch left out of a curated bag, or
lost data); such frames are left out and end the episode.

The curation removes branches from the middle of a demonstration, and a tool that knows nothing
of a keep mask would learn from what it removed.  So ``mode`` decides how a demonstration
becomes episodes:

``'kept'``
    every run of kept frames is an episode; the removed frames are left out (a demonstration
    with a removed branch gives two episodes).  What a tool trains on is the curated data.
``'whole'``
    a demonstration is one episode with a ``keep`` flag per frame, for a tool that can mask.
``'runs'``
    every run of equal ``keep`` is an episode, so that a tool that selects whole episodes
    (robomimic's filter keys) can take the curated ones, or all of them.
"""

from dataclasses import dataclass

import numpy as np

from umanip_ros.core import checks
from umanip_ros.core.errors import DataError

MODES = ('kept', 'whole', 'runs')
#: A command older than this has stopped being sent (see the module docstring).
HOLD_S = 0.1


@dataclass
class Episode:
    """Frames of one episode, at ``fps``.

    Attributes
    ----------
    demonstration : int
        The dataset's episode (demonstration) it comes from.
    source : str
        That demonstration's bag.
    start_ns : int
        Log time of frame 0.
    states : (n, ds) float64
    actions : (n, da) float64
    keep : (n,) bool
        Whether the curation kept the command of each frame.
    """

    demonstration: int
    source: str
    start_ns: int
    states: np.ndarray
    actions: np.ndarray
    keep: np.ndarray

    def __len__(self):
        return len(self.states)


def _runs(mask, values=None):
    """``(lo, hi)`` of the runs of true ``mask`` (cut where ``values`` changes, if given)."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    runs = list(zip(edges[::2], edges[1::2]))
    if values is None:
        return runs
    out = []
    for lo, hi in runs:
        cuts = np.flatnonzero(np.diff(values[lo:hi].astype(np.int8))) + 1 + lo
        bounds = [lo, *cuts.tolist(), hi]
        out += list(zip(bounds[:-1], bounds[1:]))
    return out


def episodes(dataset, keep, fps, mode='kept', hold_s=HOLD_S):
    """The dataset's demonstrations as frames at ``fps``, cut into episodes by ``mode``.

    Parameters
    ----------
    dataset : Dataset
    keep : (N,) bool
        The keep mask of the samples (all true for data that was not curated).
    fps : int
        Frames per second.
    mode : str
        ``'kept'``, ``'whole'`` or ``'runs'`` (see the module docstring).
    hold_s : float
        A command older than this at a frame's time leaves the frame out.

    Returns
    -------
    list of Episode
        In the order of the demonstrations, then of time; none is empty.
    """
    fps = checks.integer(fps, 'fps', low=1)
    hold_ns = checks.positive(hold_s, 'hold_s') * 1e9
    checks.one_of(mode, 'mode', MODES)
    keep = np.asarray(keep)
    if keep.dtype != bool or keep.shape != (len(dataset),):
        raise DataError(f'keep: expected a boolean mask of shape ({len(dataset)},), got dtype '
                        f'{keep.dtype} shape {keep.shape}')
    out = []
    for e in range(dataset.n_episodes):
        rows = np.flatnonzero(dataset.episodes == e)
        if not len(rows):
            continue
        t = dataset.stamps_ns[rows]
        span_ns = int(t[-1] - t[0])
        k = np.arange(span_ns * fps // 10 ** 9 + 1)
        offsets = (k * 10 ** 9) // fps       # exact integer ns, no drift over long demos
        frame_t = t[0] + offsets
        in_force = np.searchsorted(t, frame_t, side='right') - 1
        fresh = (frame_t - t[in_force]) <= hold_ns
        rel, frame_rel = (t - t[0]).astype(np.float64), offsets.astype(np.float64)
        states = np.stack([np.interp(frame_rel, rel, column)
                           for column in dataset.states[rows].T], axis=1)
        actions = dataset.actions[rows][in_force]
        kept = keep[rows][in_force]
        if mode == 'kept':
            runs = _runs(fresh & kept)
        elif mode == 'whole':
            runs = _runs(fresh)
        else:
            runs = _runs(fresh, kept)
        source = dataset.sources[e] if e < len(dataset.sources) else ''
        for lo, hi in runs:
            out.append(Episode(e, source, int(frame_t[lo]), states[lo:hi], actions[lo:hi],
                               kept[lo:hi]))
    return out
