"""SessionWatcher: complete bags only, each read once, changes and unreadable bags, and
``concatenate``, which joins the bags' datasets."""

import os
import shutil

import numpy as np
import pytest

from umanip_ros.core.data.dataset import concatenate, Dataset
from umanip_ros.core.data.watch import SessionWatcher
from umanip_ros.core.errors import ConfigError, DataError


def _counting(watcher_read):
    calls = []

    def read(path):
        calls.append(path.name)
        return watcher_read(path)
    return read, calls


def _real_read():
    from umanip_ros.core.data.bag_reader import read_dataset
    return lambda path: read_dataset([path])


def test_a_bag_counts_once_it_stood_still_for_two_polls_and_is_read_once(tmp_path, toy_bags):
    read, calls = _counting(_real_read())
    w = SessionWatcher(tmp_path / 's', read=read)
    assert w.poll().bags == [] and not w.poll().changed     # no folder yet: nothing, no error
    toy_bags(tmp_path / 's', [1, -1])
    first = w.poll()
    assert first.bags == [] and not first.changed and calls == []   # seen once: not yet
    second = w.poll()
    assert [p.name for p in second.bags] == ['demo_000', 'demo_001'] and second.changed
    assert [p.name for p in second.added] == ['demo_000', 'demo_001']
    ds = second.dataset()
    assert ds.n_episodes == 2 and [os.path.basename(s) for s in ds.sources] == \
        ['demo_000', 'demo_001']
    third = w.poll()
    assert not third.changed and len(third.datasets) == 2 and calls == ['demo_000', 'demo_001']


def test_a_bag_still_being_written_waits_until_it_stops_changing(tmp_path, toy_bags):
    read, calls = _counting(_real_read())
    [bag] = toy_bags(tmp_path / 'src', [1])
    session = tmp_path / 's'
    session.mkdir()
    w = SessionWatcher(session, read=read)
    # A copy in progress: metadata first, the storage file growing.
    target = session / bag.name
    target.mkdir()
    shutil.copy(bag / 'metadata.yaml', target)
    storage = next(bag.glob('*.mcap'))
    data = storage.read_bytes()
    for part in (data[:100], data[:len(data) // 2], data):
        (target / storage.name).write_bytes(part)
        assert w.poll().bags == [] and calls == []
    assert [p.name for p in w.poll().bags] == ['demo_000'] and calls == ['demo_000']


def test_a_removed_bag_goes_and_a_replaced_one_is_read_again(tmp_path, toy_bags):
    read, calls = _counting(_real_read())
    session = tmp_path / 's'
    toy_bags(session, [1, -1])
    w = SessionWatcher(session, read=read)
    w.poll()
    before = w.poll().dataset()
    shutil.rmtree(session / 'demo_001')                      # the relay's discard
    gone = w.poll()
    assert [p.name for p in gone.removed] == ['demo_001'] and gone.changed
    assert [p.name for p in gone.bags] == ['demo_000']
    toy_bags(tmp_path / 'other', [1, 1], seed=5)             # a new demo_001, other samples
    os.rename(tmp_path / 'other' / 'demo_001', session / 'demo_001')
    w.poll()
    again = w.poll()
    assert [p.name for p in again.added] == ['demo_001']
    assert calls == ['demo_000', 'demo_001', 'demo_001']
    after = again.dataset()
    assert not np.array_equal(before.states[before.episodes == 1],
                              after.states[after.episodes == 1])


def test_an_unreadable_bag_is_reported_once_and_skipped_until_it_changes(tmp_path, toy_bags):
    session = tmp_path / 's'
    toy_bags(session, [1])
    broken = session / 'demo_001'
    broken.mkdir()
    (broken / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9}\n')
    (broken / 'demo_001.mcap').write_bytes(b'\x89MCAP0\r\n' + b'\0' * 16)
    w = SessionWatcher(session)
    w.poll()
    state = w.poll()
    assert [p.name for p in state.bags] == ['demo_000']
    [(path, reason)] = state.failed
    assert path.name == 'demo_001' and 'demo_001' in reason
    assert list(state.skipped) == [path]
    later = w.poll()
    assert later.failed == [] and list(later.skipped) == [path] and not later.changed
    # Fixed (rewritten): read again, and now it counts.
    shutil.rmtree(broken)
    toy_bags(tmp_path / 'fixed', [-1])
    os.rename(tmp_path / 'fixed' / 'demo_000', broken)
    w.poll()
    fixed = w.poll()
    assert [p.name for p in fixed.bags] == ['demo_000', 'demo_001'] and not fixed.skipped


def test_subfolders_to_skip_are_not_searched_and_a_file_is_refused(tmp_path, toy_bags):
    session = tmp_path / 's'
    toy_bags(session, [1])
    toy_bags(session / 'coach', [1])
    w = SessionWatcher(session, skip=('coach',))
    w.poll()
    assert [p.name for p in w.poll().bags] == ['demo_000']
    (tmp_path / 'f').write_text('')
    with pytest.raises(ConfigError, match="'session_dir'.*is a file"):
        SessionWatcher(tmp_path / 'f')
    with pytest.raises(ConfigError, match='state_names'):
        SessionWatcher(session, state_names=('x', 'nope'))


def test_concatenate_renumbers_the_demonstrations_in_order():
    def ds(n_episodes, k):
        episodes = np.repeat(np.arange(n_episodes), 2)
        return Dataset(np.full((len(episodes), 2), k, float), np.zeros((len(episodes), 2)),
                       episodes, np.arange(len(episodes)), sources=[f'b{k}'] * n_episodes)
    joined = concatenate([ds(1, 0), ds(2, 1)])
    assert joined.episodes.tolist() == [0, 0, 1, 1, 2, 2]
    assert joined.sources == ['b0', 'b1', 'b1'] and joined.states[2:, 0].tolist() == [1] * 4
    other = ds(1, 2)
    other.state_names = ('x', 'z')
    with pytest.raises(DataError, match='differ'):
        concatenate([ds(1, 0), other])
    with pytest.raises(DataError, match='no datasets'):
        concatenate([])
