"""Curated data for learning tools: the keep mask, LeRobot v3.0 and robomimic exports, each read
back with an independent reader (pyarrow, h5py), and the LeRobot export loaded by LeRobot."""

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pyarrow.parquet as pq
import pytest

from umanip_ros import cli
from umanip_ros.core.curation.export import export, load
from umanip_ros.core.curation.params import CurationParams
from umanip_ros.core.curation.pipeline import curate
from umanip_ros.core.data import bag_reader, keep_mask
from umanip_ros.core.errors import DataError
from umanip_ros.core.evaluation.experiment import write_demonstration_bags
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.core.teleop.teacher import generate_demonstrations

REPO = Path(__file__).resolve().parents[3]
SMALL = dict(uncertainty_steps=300, policy_steps=300)


@pytest.fixture(scope='module')
def curation(tmp_path_factory):
    """A curation of the one-obstacle scenario that removes branches from the middle."""
    scenario = load_scenario('one_obstacle')
    root = tmp_path_factory.mktemp('export')
    write_demonstration_bags(generate_demonstrations(scenario, n=10, seed=3), scenario,
                             root / 'session_1')
    summary = curate([root / 'session_1'], root / 'curated', CurationParams(**SMALL),
                     train_raw=False)
    assert 0 < summary['counts']['removed'] < summary['counts']['samples']
    return root / 'curated'


@pytest.fixture(scope='module')
def holes(curation, tmp_path_factory):
    """The same inputs with a keep mask that removes a branch from the middle of every
    demonstration (30 % to 60 % of it): what a curation of a two-obstacle course does."""
    folder = tmp_path_factory.mktemp('holes')
    (folder / 'report.json').write_text((curation / 'report.json').read_text())
    dataset, _ = load(curation)
    keep = np.ones(len(dataset), bool)
    for e in range(dataset.n_episodes):
        rows = np.flatnonzero(dataset.episodes == e)
        keep[rows[int(0.3 * len(rows)):int(0.6 * len(rows))]] = False
    keep_mask.write_keep_mask(folder / keep_mask.KEEP_MASK, dataset, keep)
    return folder


def _read_data(folder):
    tables = [pq.read_table(p) for p in sorted((folder / 'data').glob('chunk-*/file-*.parquet'))]
    return {name: np.concatenate([np.asarray(t[name].to_pylist()) for t in tables])
            for name in tables[0].column_names}


def test_the_keep_mask_lies_beside_the_report_and_joins_the_bags(curation):
    report = json.loads((curation / 'report.json').read_text())
    assert report['outputs']['keep_mask'] == str(curation / keep_mask.KEEP_MASK)
    assert report['source']['command_topic'] == '/lbr/command/twist'
    lines = (curation / keep_mask.KEEP_MASK).read_text().splitlines()
    assert lines[0] == 'demonstration,bag,stamp_ns,kept'
    mask = keep_mask.read_keep_mask(curation / keep_mask.KEEP_MASK)
    assert len(mask['kept']) == report['counts']['samples']
    assert int((~mask['kept']).sum()) == report['counts']['removed']
    for demo in report['removed_per_demonstration']:
        rows = mask['demonstration'] == demo['demonstration']
        assert int((~mask['kept'][rows]).sum()) == demo['removed']
        assert {mask['bag'][i] for i in np.flatnonzero(rows)} == {Path(demo['source']).name}
    # Joined by (bag, log time) with the curated bags: exactly the kept rows are in them.
    curated = bag_reader.read_dataset(curation / 'bags')
    in_bags = {(Path(curated.sources[e]).name, t)
               for e, t in zip(curated.episodes.tolist(), curated.stamps_ns.tolist())}
    rows = set(zip(mask['bag'], mask['stamp_ns'].tolist()))
    assert in_bags == {r for r, k in zip(zip(mask['bag'], mask['stamp_ns'].tolist()),
                                         mask['kept']) if k} and in_bags < rows


def test_a_curation_output_loads_with_its_keep_mask(curation, tmp_path):
    dataset, keep = load(curation)
    mask = keep_mask.read_keep_mask(curation / keep_mask.KEEP_MASK)
    np.testing.assert_array_equal(keep, mask['kept'])
    np.testing.assert_array_equal(dataset.stamps_ns, mask['stamp_ns'])
    # A mask that does not fit its inputs any more is named.
    broken = tmp_path / 'broken'
    broken.mkdir()
    (broken / 'report.json').write_text((curation / 'report.json').read_text())
    text = (curation / keep_mask.KEEP_MASK).read_text().splitlines()
    (broken / keep_mask.KEEP_MASK).write_text('\n'.join(text[:-1]) + '\n')
    with pytest.raises(DataError, match='does not match the samples of the inputs'):
        load(broken)


@pytest.mark.parametrize('episodes', ['kept', 'whole'])
def test_lerobot_export_reads_back_with_pyarrow(holes, tmp_path, episodes):
    out = tmp_path / 'lerobot'
    fps = 25
    summary = export(holes, out, 'lerobot', fps=fps, episodes=episodes)
    info = json.loads((out / 'meta' / 'info.json').read_text())
    assert info['codebase_version'] == 'v3.0' and info['fps'] == fps
    assert info['robot_type'] == 'kuka_lbr_iiwa7' and info['video_path'] is None
    assert info['chunks_size'] == 1000 and info['data_files_size_in_mb'] == 100
    assert info['data_path'] == 'data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet'
    feats = info['features']
    assert feats['observation.state'] == {'dtype': 'float32', 'shape': [2], 'names': ['x', 'y']}
    assert feats['action'] == {'dtype': 'float32', 'shape': [2], 'names': ['vx', 'vy']}
    assert feats['timestamp']['dtype'] == 'float32'
    assert all(feats[k]['dtype'] == 'int64' for k in ('frame_index', 'episode_index', 'index',
                                                      'task_index'))
    assert ('keep' in feats) == (episodes == 'whole')
    data = _read_data(out)
    n = len(data['index'])
    assert info['total_frames'] == n == summary['frames']
    assert info['splits'] == {'train': f'0:{info["total_episodes"]}'} and info['total_tasks'] == 1
    np.testing.assert_array_equal(data['index'], np.arange(n))
    # LeRobot's rule: timestamp == frame_index / fps within 1e-4 s.
    assert np.abs(data['timestamp'] - data['frame_index'] / fps).max() < 1e-4
    assert data['observation.state'].shape == (n, 2)

    episodes_table = pq.read_table(out / 'meta' / 'episodes' / 'chunk-000' / 'file-000.parquet')
    eps = episodes_table.to_pylist()
    assert len(eps) == info['total_episodes']
    for i, ep in enumerate(eps):
        lo, hi = ep['dataset_from_index'], ep['dataset_to_index']
        assert ep['episode_index'] == i and ep['length'] == hi - lo > 0
        assert (data['episode_index'][lo:hi] == i).all()
        np.testing.assert_array_equal(data['frame_index'][lo:hi], np.arange(hi - lo))
        assert ep['tasks'] == [summary.get('task', ep['tasks'][0])]
        assert (ep['data/chunk_index'], ep['data/file_index']) == (0, 0)
        np.testing.assert_allclose(ep['stats/action/mean'], data['action'][lo:hi].mean(axis=0),
                                   rtol=1e-6)
        assert ep['stats/observation.state/count'] == [hi - lo]
    assert eps[-1]['dataset_to_index'] == n
    tasks = pq.read_table(out / 'meta' / 'tasks.parquet').to_pylist()
    assert tasks == [{'task_index': 0, 'task': eps[0]['tasks'][0]}]

    stats = json.loads((out / 'meta' / 'stats.json').read_text())
    state = data['observation.state'].astype(np.float64)
    np.testing.assert_allclose(stats['observation.state']['min'], state.min(axis=0))
    np.testing.assert_allclose(stats['observation.state']['q50'], np.median(state, axis=0))
    assert set(stats['action']) == {'min', 'max', 'mean', 'std', 'count', 'q01', 'q10', 'q50',
                                    'q90', 'q99'}
    assert stats['timestamp']['count'] == [n]

    dataset, keep = load(holes)
    if episodes == 'kept':
        # The curated data, cut at its holes: two episodes of kept frames per demonstration.
        assert info['total_episodes'] == 2 * dataset.n_episodes
        assert summary['kept_samples'] == int(keep.sum())
        assert abs(n / (fps * summary['samples'] / 100) - keep.mean()) < 0.05
    else:
        assert info['total_episodes'] == dataset.n_episodes
        assert abs(data['keep'].mean() - keep.mean()) < 0.02
    demos = [ep['source/demonstration'] for ep in eps]
    assert demos == sorted(demos) and set(demos) <= set(range(dataset.n_episodes))


def test_lerobot_data_files_hold_whole_episodes(holes, tmp_path):
    from umanip_ros.core.data import frames, lerobot
    dataset, keep = load(holes)
    cut = frames.episodes(dataset, keep, 100, 'whole')
    info = lerobot.write_lerobot(tmp_path / 'd', cut, 100, ('x', 'y'), ('vx', 'vy'), 'task',
                                 keep_feature=True, data_files_size_in_mb=1e-2)
    files = sorted((tmp_path / 'd' / 'data').glob('chunk-000/file-*.parquet'))
    assert len(files) > 2
    eps = pq.read_table(tmp_path / 'd' / 'meta' / 'episodes' / 'chunk-000' /
                        'file-000.parquet').to_pylist()
    for ep in eps:
        table = pq.read_table(files[ep['data/file_index']])
        indices = table['index'].to_pylist()
        assert indices[0] <= ep['dataset_from_index'] and ep['dataset_to_index'] - 1 <= \
            indices[-1]
    assert sum(pq.read_table(f).num_rows for f in files) == info['total_frames']


def test_robomimic_export_reads_back_with_h5py(holes, tmp_path, capsys):
    out = tmp_path / 'robomimic'
    assert cli.main(['export', str(holes), '--format', 'robomimic', '--out', str(out),
                     '--fps', '20']) == 0
    with h5py.File(out / 'low_dim.hdf5', 'r') as f:
        demos = sorted(f['data'].keys(), key=lambda name: int(name.split('_')[1]))
        env = json.loads(f['data'].attrs['env_args'])
        assert {'env_name', 'type', 'env_kwargs'} <= set(env)
        assert env['env_kwargs']['fps'] == 20
        total = 0
        for name in demos:
            demo = f['data'][name]
            n = demo.attrs['num_samples']
            assert demo['obs/state'].shape == (n, 2) and demo['actions'].shape == (n, 2)
            assert demo['next_obs/state'].shape == (n, 2)
            np.testing.assert_array_equal(demo['next_obs/state'][:-1], demo['obs/state'][1:])
            assert demo['dones'][-1] == 1 and demo['dones'][:-1].sum() == 0
            total += n
        assert f['data'].attrs['total'] == total
        raw = [x.decode() for x in f['mask/raw'][:]]
        curated = [x.decode() for x in f['mask/curated'][:]]
        assert raw == [f'demo_{i}' for i in range(len(demos))]
        assert set(curated) < set(raw) and curated
        assert all(f['data'][name].attrs['kept'] for name in curated)
        assert not any(f['data'][name].attrs['kept'] for name in set(raw) - set(curated))
        # A branch removed from the middle: each demonstration is kept, removed, kept.
        by_demo = {}
        for name in raw:
            attrs = f['data'][name].attrs
            by_demo.setdefault(int(attrs['demonstration']), []).append(bool(attrs['kept']))
        assert set(map(tuple, by_demo.values())) == {(True, False, True)}
    assert 'wrote' in capsys.readouterr().out


def test_a_folder_of_bags_exports_with_every_sample_kept(curation, tmp_path):
    session = Path(json.loads((curation / 'report.json').read_text())['inputs'][0]).parent
    summary = export(session, tmp_path / 'raw', 'lerobot', fps=10)
    assert summary['kept_samples'] == summary['samples']
    info = json.loads((tmp_path / 'raw' / 'meta' / 'info.json').read_text())
    assert info['total_episodes'] == 10
    # The curated bags give what the curation output gives with its keep mask.
    from_bags = export(curation / 'bags', tmp_path / 'bags', 'lerobot', fps=10)
    from_mask = export(curation, tmp_path / 'mask', 'lerobot', fps=10)
    assert from_bags['episodes'] == from_mask['episodes']
    assert abs(from_bags['frames'] - from_mask['frames']) <= from_mask['episodes']


def _python312():
    sys.path.insert(0, str(REPO / 'scripts'))
    try:
        import check_lerobot
    finally:
        sys.path.pop(0)
    return check_lerobot.find_python312()


@pytest.mark.slow
@pytest.mark.parametrize('episodes', ['kept', 'whole'])
def test_lerobot_itself_loads_every_frame(holes, tmp_path, episodes):
    if _python312() is None:
        pytest.skip('no Python 3.12 found (python3.12 on PATH or pyenv): lerobot 0.7.1 needs it')
    out = tmp_path / 'local_dataset'
    summary = export(holes, out, 'lerobot', fps=30, episodes=episodes)
    # The first run on a machine builds lerobot's venv (scripts/check_lerobot.py: minutes).
    result = subprocess.run([sys.executable, str(REPO / 'scripts' / 'check_lerobot.py'),
                             str(out)], capture_output=True, text=True, timeout=1800)
    assert result.returncode == 0, result.stdout + result.stderr[-3000:]
    checked = json.loads(result.stdout.strip().splitlines()[-1])
    assert checked['lerobot'] == '0.7.1'
    assert checked['frames'] == checked['rows'] == summary['frames']
    assert checked['episodes'] == summary['episodes'] and checked['fps'] == 30
    assert checked['mismatches'] == 0
