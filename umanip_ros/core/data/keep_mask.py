"""The keep mask: per sample, its demonstration, its log time and whether the curation kept it.

A curation writes it as ``keep_mask.csv`` beside ``report.json``, one row per sample in the
dataset's order, so that any tool can join it with the bags (by bag name and the command's log
time) or with ``report.json`` (by demonstration)::

    demonstration,bag,stamp_ns,kept
    0,demo_000,1700000000010000000,1

``bag`` is the bag's name (its folder under ``bags/`` of the curation); ``kept`` is 1 or 0.
"""

from pathlib import Path

import numpy as np

from umanip_ros.core.data.schema import bag_name
from umanip_ros.core.errors import DataError

KEEP_MASK = 'keep_mask.csv'
COLUMNS = ('demonstration', 'bag', 'stamp_ns', 'kept')


def write_keep_mask(path, dataset, keep):
    """Write the keep mask of ``dataset`` (``keep``: (N,) bool) to ``path``; returns the path."""
    keep = np.asarray(keep, dtype=bool)
    if keep.shape != (len(dataset),):
        raise DataError(f'keep: expected shape ({len(dataset)},), got {keep.shape}')
    names = [bag_name(s) for s in dataset.sources]
    path = Path(path)
    tmp = path.with_suffix(path.suffix + '.tmp')
    with open(tmp, 'w', encoding='utf8') as stream:
        stream.write(','.join(COLUMNS) + '\n')
        stream.writelines(f'{e},{names[e]},{t},{k}\n' for e, t, k in zip(
            dataset.episodes.tolist(), dataset.stamps_ns.tolist(), keep.astype(int).tolist()))
    tmp.replace(path)
    return path


def read_keep_mask(path):
    """The columns of a keep mask file: demonstration, bag, stamp_ns (arrays) and kept (bool).

    Raises
    ------
    DataError
        The file is missing or is not a keep mask.
    """
    path = Path(path)
    try:
        with open(path, encoding='utf8') as stream:
            header = stream.readline().strip()
            empty = not stream.readline()
        if header != ','.join(COLUMNS):
            raise DataError(f'{path}: expected the columns {",".join(COLUMNS)}, got {header!r}')
        if empty:
            numbers, bags = np.zeros((0, 3), dtype=np.int64), []
        else:
            # numpy's C parser: a million rows in well under a second.
            numbers = np.loadtxt(path, delimiter=',', skiprows=1, usecols=(0, 2, 3),
                                 dtype=np.int64, ndmin=2)
            bags = np.loadtxt(path, delimiter=',', skiprows=1, usecols=(1,), dtype=str,
                              ndmin=1).tolist()
    except (OSError, UnicodeDecodeError) as err:
        raise DataError(f'{path}: cannot read the keep mask ({err})') from err
    except ValueError as err:
        raise DataError(f'{path}: expected rows of {",".join(COLUMNS)} with integers in '
                        f'demonstration, stamp_ns and kept ({err})') from err
    return {'demonstration': numbers[:, 0], 'bag': bags, 'stamp_ns': numbers[:, 1],
            'kept': numbers[:, 2] == 1}
