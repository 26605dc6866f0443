"""Demonstrations at a fixed frame rate: the command in force, interpolated states, holes, and
the three ways of cutting episodes."""

import numpy as np
import pytest

from umanip_ros.core.data import frames
from umanip_ros.core.data.dataset import Dataset
from umanip_ros.core.errors import ConfigError, DataError

T0 = 1_700_000_000_000_000_000
MS = 1_000_000


def _dataset(stamps_ms, episodes=None):
    stamps = T0 + np.asarray(stamps_ms, dtype=np.int64) * MS
    n = len(stamps)
    t = (stamps - T0) / 1e9
    states = np.column_stack([t, 2 * t])                # x = t, y = 2 t: easy to interpolate
    actions = np.column_stack([np.arange(n), -np.arange(n)]).astype(float)
    episodes = np.zeros(n, dtype=np.int64) if episodes is None else np.asarray(episodes)
    return Dataset(states, actions, episodes, stamps, sources=['a', 'b'][:episodes.max() + 1])


def test_frames_take_the_command_in_force_and_the_state_at_their_time():
    ds = _dataset([0, 7, 20, 26, 40, 51, 60])           # irregular commands
    (ep,) = frames.episodes(ds, np.ones(len(ds), bool), fps=50)   # a frame every 20 ms
    assert len(ep) == 4 and ep.start_ns == T0 and ep.demonstration == 0 and ep.source == 'a'
    # At 0, 20, 40, 60 ms the commands in force are 0, 2, 4, 6 (a command at the frame's time
    # is in force).
    np.testing.assert_array_equal(ep.actions[:, 0], [0, 2, 4, 6])
    np.testing.assert_allclose(ep.states, [[0, 0], [0.02, 0.04], [0.04, 0.08], [0.06, 0.12]])
    ds = _dataset([0, 7, 26, 51])
    (ep,) = frames.episodes(ds, np.ones(4, bool), fps=50)
    np.testing.assert_array_equal(ep.actions[:, 0], [0, 1, 2])   # 0, 20 and 40 ms: held


def test_frames_at_exact_integer_times_over_a_long_demonstration():
    stamps = np.arange(0, 3_600_000, 10)                 # an hour at 100 Hz
    ds = _dataset(stamps)
    (ep,) = frames.episodes(ds, np.ones(len(ds), bool), fps=30)
    assert len(ep) == 108000          # 0 .. 3599.99 s: frames at 0 .. 3599.9667 s
    # Frame k sits at floor(k * 1e9 / 30) ns: the state (x = t) tells it, without drift.
    k = np.arange(len(ep))
    np.testing.assert_allclose(ep.states[:, 0], (k * 10 ** 9 // 30) / 1e9, atol=1e-9)


def test_a_hole_ends_the_episode_and_the_modes_cut_differently():
    # 0..490 ms every 10 ms, a 300 ms hole (a removed branch written out of a curated bag), then
    # 800..1290 ms.  Samples 10..19 (100..190 ms) are removed.
    ms = np.concatenate([np.arange(0, 500, 10), np.arange(800, 1300, 10)])
    ds = _dataset(ms)
    keep = np.ones(len(ds), bool)
    keep[10:20] = False
    kept = frames.episodes(ds, keep, fps=10)
    # Frames every 100 ms: 0 kept | 100 removed | 200..400 kept | 500, 600, 700 stale (the last
    # command is > 0.1 s old at 600 and 700; at 500 it is 10 ms old) | 800..1200 kept.
    starts = [(round((e.start_ns - T0) / MS), len(e)) for e in kept]
    assert starts == [(0, 1), (200, 4), (800, 5)]
    assert all(e.keep.all() for e in kept)
    whole = frames.episodes(ds, keep, fps=10, mode='whole')
    assert [len(e) for e in whole] == [6, 5]
    assert whole[0].keep.tolist() == [True, False, True, True, True, True]
    runs = frames.episodes(ds, keep, fps=10, mode='runs')
    cut = [(len(e), bool(e.keep.all())) for e in runs]
    assert cut == [(1, True), (1, False), (4, True), (5, True)]


def test_two_demonstrations_stay_apart_and_bad_arguments_are_named():
    ds = _dataset([0, 10, 20, 1000, 1010], episodes=[0, 0, 0, 1, 1])
    eps = frames.episodes(ds, np.ones(5, bool), fps=100)
    assert [(e.demonstration, e.source, len(e)) for e in eps] == [(0, 'a', 3), (1, 'b', 2)]
    with pytest.raises(ConfigError, match='fps'):
        frames.episodes(ds, np.ones(5, bool), fps=0)
    with pytest.raises(ConfigError, match='mode'):
        frames.episodes(ds, np.ones(5, bool), fps=10, mode='split')
    with pytest.raises(DataError, match='keep'):
        frames.episodes(ds, np.ones(4, bool), fps=10)
