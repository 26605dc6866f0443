"""Writing a LeRobot dataset (codebase version v3.0) of low-dimensional frames, with pyarrow.

lerobot itself needs Python >= 3.12 and the ROS 2 Jazzy wheels need 3.11, so the files are
written here as a v3.0 reader expects them (``scripts/check_lerobot.py`` loads the result with
lerobot's own ``LeRobotDataset``)::

    meta/info.json                              codebase_version, fps, features, totals, paths
    meta/stats.json                             min max mean std count q01 q10 q50 q90 q99
    meta/tasks.parquet                          task -> task_index
    meta/episodes/chunk-000/file-000.parquet    one row per episode: length, where its frames
                                                are, per-episode stats, and which demonstration
                                                (bag, log time) it comes from
    data/chunk-000/file-000.parquet             one row per frame, many episodes per file

Features: ``observation.state`` (the state fields, float32), ``action`` (the action fields,
float32), optionally ``keep`` (bool, the curation's keep mask), and LeRobot's defaults
``timestamp`` (float32, ``frame_index / fps``), ``frame_index``, ``episode_index``, ``index``,
``task_index`` (int64).  Frames come from :func:`umanip_ros.core.data.frames.episodes`.
"""

import json
from pathlib import Path

import numpy as np

from umanip_ros.core.errors import DataError

CODEBASE_VERSION = 'v3.0'
ROBOT_TYPE = 'kuka_lbr_iiwa7'
CHUNKS_SIZE = 1000
DATA_FILES_SIZE_IN_MB = 100
VIDEO_FILES_SIZE_IN_MB = 200
DATA_PATH = 'data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet'
EPISODES_PATH = 'meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet'
#: The quantiles LeRobot's statistics hold (q01 ... q99).
QUANTILES = {'q01': 0.01, 'q10': 0.10, 'q50': 0.50, 'q90': 0.90, 'q99': 0.99}
_INDEX_FEATURES = ('frame_index', 'episode_index', 'index', 'task_index')


def features(state_names, action_names, keep_feature):
    """The ``features`` of ``meta/info.json``: dtype, shape and names of every column."""
    out = {'observation.state': {'dtype': 'float32', 'shape': [len(state_names)],
                                 'names': list(state_names)},
           'action': {'dtype': 'float32', 'shape': [len(action_names)],
                      'names': list(action_names)}}
    if keep_feature:
        out['keep'] = {'dtype': 'bool', 'shape': [1], 'names': None}
    out['timestamp'] = {'dtype': 'float32', 'shape': [1], 'names': None}
    for name in _INDEX_FEATURES:
        out[name] = {'dtype': 'int64', 'shape': [1], 'names': None}
    return out


def stats(values):
    """LeRobot's statistics of (n, d) values: per dimension lists, ``count`` as [n]."""
    v = np.asarray(values, dtype=np.float64).reshape(len(values), -1)
    out = {'min': v.min(axis=0), 'max': v.max(axis=0), 'mean': v.mean(axis=0),
           'std': v.std(axis=0)}
    out = {k: x.tolist() for k, x in out.items()}
    out['count'] = [len(v)]
    for name, q in QUANTILES.items():
        out[name] = np.quantile(v, q, axis=0).tolist()
    return out


def _columns(episodes, fps, keep_feature):
    """Every frame's feature values, in feature order, as numpy arrays."""
    lengths = np.array([len(e) for e in episodes])
    frame_index = np.concatenate([np.arange(n) for n in lengths])
    # float32 as stored, so that the statistics are those of the data a reader gets.
    columns = {'observation.state': np.concatenate([e.states for e in episodes]).astype(
        np.float32), 'action': np.concatenate([e.actions for e in episodes]).astype(np.float32)}
    if keep_feature:
        columns['keep'] = np.concatenate([e.keep for e in episodes])
    columns['timestamp'] = (frame_index / fps).astype(np.float32)
    columns['frame_index'] = frame_index.astype(np.int64)
    columns['episode_index'] = np.repeat(np.arange(len(episodes)), lengths).astype(np.int64)
    columns['index'] = np.arange(int(lengths.sum()), dtype=np.int64)
    columns['task_index'] = np.zeros(int(lengths.sum()), dtype=np.int64)
    return columns


def _arrow_column(pa, values):
    if values.ndim == 2:
        flat = pa.array(values.astype(np.float32).reshape(-1), type=pa.float32())
        return pa.FixedSizeListArray.from_arrays(flat, values.shape[1])
    return pa.array(values)


def _tasks_table(pa, task):
    # pandas' index metadata: lerobot reads this file with pandas and names tasks by the index.
    pandas = {'index_columns': ['task'], 'column_indexes': [
        {'name': None, 'field_name': None, 'pandas_type': 'unicode', 'numpy_type': 'object',
         'metadata': {'encoding': 'UTF-8'}}],
        'columns': [{'name': 'task_index', 'field_name': 'task_index', 'pandas_type': 'int64',
                     'numpy_type': 'int64', 'metadata': None},
                    {'name': 'task', 'field_name': 'task', 'pandas_type': 'unicode',
                     'numpy_type': 'object', 'metadata': None}],
        'attributes': {}, 'creator': {'library': 'pyarrow', 'version': pa.__version__},
        'pandas_version': '2.2.0'}
    table = pa.table({'task_index': pa.array([0], pa.int64()), 'task': pa.array([task])})
    return table.replace_schema_metadata({b'pandas': json.dumps(pandas).encode()})


def write_lerobot(out, episodes, fps, state_names, action_names, task, keep_feature=False,
                  robot_type=ROBOT_TYPE, data_files_size_in_mb=DATA_FILES_SIZE_IN_MB):
    """Write ``episodes`` as a LeRobot v3.0 dataset into the folder ``out``.

    Parameters
    ----------
    out : path
        A new or empty folder.
    episodes : list of Episode
        From :func:`umanip_ros.core.data.frames.episodes`, at ``fps``.
    fps : int
    state_names, action_names : sequence of str
        The names of the state and action columns.
    task : str
        The task of every episode.
    keep_feature : bool
        Add the ``keep`` feature (the mask of whole demonstrations).
    robot_type : str
    data_files_size_in_mb : int
        Episodes are grouped into data files of about this size (an episode is never split).

    Returns
    -------
    dict
        The ``info.json`` written.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq
    if not episodes:
        raise DataError(f'{out}: no frames to export; expected at least one episode')
    out = Path(out)
    columns = _columns(episodes, fps, keep_feature)
    feats = features(state_names, action_names, keep_feature)
    row_bytes = sum(v.dtype.itemsize * (v.shape[1] if v.ndim == 2 else 1)
                    for v in columns.values())
    rows_per_file = max(1, int(data_files_size_in_mb * 1e6 // row_bytes))
    lengths = [len(e) for e in episodes]
    starts = np.concatenate(([0], np.cumsum(lengths)))
    # Whole episodes into files of at most rows_per_file rows (one longer episode gets its own).
    groups, current, rows = [], [], 0
    for i, n in enumerate(lengths):
        if current and rows + n > rows_per_file:
            groups.append(current)
            current, rows = [], 0
        current.append(i)
        rows += n
    groups.append(current)
    location = {}
    for number, group in enumerate(groups):
        chunk, file = divmod(number, CHUNKS_SIZE)
        lo, hi = starts[group[0]], starts[group[-1] + 1]
        table = pa.table({name: _arrow_column(pa, values[lo:hi])
                          for name, values in columns.items()})
        path = out / DATA_PATH.format(chunk_index=chunk, file_index=file)
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, path)
        location.update({i: (chunk, file) for i in group})

    rows = {'episode_index': list(range(len(episodes))),
            'tasks': [[task]] * len(episodes), 'length': lengths,
            'data/chunk_index': [location[i][0] for i in range(len(episodes))],
            'data/file_index': [location[i][1] for i in range(len(episodes))],
            'dataset_from_index': starts[:-1].tolist(), 'dataset_to_index': starts[1:].tolist()}
    per_episode = [{name: stats(values[starts[i]:starts[i + 1]])
                    for name, values in columns.items()} for i in range(len(episodes))]
    for name in columns:
        for stat in ('min', 'max', 'mean', 'std', 'count', *QUANTILES):
            rows[f'stats/{name}/{stat}'] = [s[name][stat] for s in per_episode]
    rows['meta/episodes/chunk_index'] = [0] * len(episodes)
    rows['meta/episodes/file_index'] = [0] * len(episodes)
    # Where each episode comes from, so that it can be joined with the curation's report.
    rows['source/demonstration'] = [e.demonstration for e in episodes]
    rows['source/bag'] = [e.source for e in episodes]
    rows['source/start_stamp_ns'] = [e.start_ns for e in episodes]
    path = out / EPISODES_PATH.format(chunk_index=0, file_index=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(rows), path)
    pq.write_table(_tasks_table(pa, task), out / 'meta' / 'tasks.parquet')

    (out / 'meta' / 'stats.json').write_text(json.dumps(
        {name: stats(values) for name, values in columns.items()}, indent=2) + '\n')
    info = {'codebase_version': CODEBASE_VERSION, 'robot_type': robot_type, 'fps': int(fps),
            'total_episodes': len(episodes), 'total_frames': int(starts[-1]), 'total_tasks': 1,
            'chunks_size': CHUNKS_SIZE, 'data_files_size_in_mb': int(data_files_size_in_mb),
            'video_files_size_in_mb': VIDEO_FILES_SIZE_IN_MB,
            'data_path': DATA_PATH, 'video_path': None, 'features': feats,
            'splits': {'train': f'0:{len(episodes)}'}}
    (out / 'meta' / 'info.json').write_text(json.dumps(info, indent=4) + '\n')
    return info
