"""Exporting curated demonstrations for machine-learning tools: LeRobot v3.0 and robomimic.

``umanip export --format lerobot|robomimic SRC --out DIR`` calls :func:`export`.  ``SRC`` is a
curation's output folder (``report.json`` and ``keep_mask.csv``: its input bags are read again
with the curation's state, action and topics, and the keep mask joined sample by sample) or bags
(every sample kept; a folder of curated bags has its holes where the removed branches were).
The demonstrations become frames at ``fps`` (:mod:`umanip_ros.core.data.frames`):

- LeRobot: by default every run of kept frames is an episode (``episodes='kept'``), because
  LeRobot's trainers know no mask and would otherwise learn from what the curation removed;
  ``episodes='whole'`` keeps each demonstration whole with a boolean ``keep`` feature instead.
- robomimic: every run of kept or of removed frames is a demonstration, and the curation is the
  filter key ``curated`` (``raw``: all of them).
"""

import json
from pathlib import Path

import numpy as np

from umanip_ros.core import checks
from umanip_ros.core.data import frames, keep_mask, lerobot, robomimic
from umanip_ros.core.data.schema import bag_name, DEFAULT_ACTION, DEFAULT_STATE
from umanip_ros.core.errors import BagFormatError, DataError
from umanip_ros.core.files import prepare_output

FORMATS = ('lerobot', 'robomimic')
LEROBOT_EPISODES = ('kept', 'whole')
DEFAULT_FPS = 30
DEFAULT_TASK = 'move the end effector to the goal as demonstrated'
REPORT = 'report.json'


def _from_curation(folder, source):
    """The dataset a curation read, and its keep mask; ``source`` gives the kinematics."""
    from umanip_ros.core.data import bag_reader
    from umanip_ros.core.robot import iiwa7
    report = json.loads((folder / REPORT).read_text())
    mask_file = folder / keep_mask.KEEP_MASK
    if not mask_file.is_file():
        raise DataError(f'{folder}: has {REPORT} but no {keep_mask.KEEP_MASK}; it was curated by '
                        'an older umanip: curate it again, or export its bags/ folder')
    missing = [p for p in report['inputs'] if not Path(p).exists()]
    if missing:
        raise BagFormatError(f'{folder}: its input {missing[0]} no longer exists; export the '
                             f'curated bags {folder / "bags"} instead (all their samples kept)')
    topics = report.get('source', {})
    source = iiwa7.bag_source(**topics) if topics else source
    dataset = bag_reader.read_dataset(report['inputs'], report['state_names'],
                                      report['action_names'], source=source)
    mask = keep_mask.read_keep_mask(mask_file)
    bags = [bag_name(s) for s in dataset.sources]
    same = (len(mask['kept']) == len(dataset)
            and np.array_equal(mask['demonstration'], dataset.episodes)
            and np.array_equal(mask['stamp_ns'], dataset.stamps_ns)
            and mask['bag'] == [bags[e] for e in dataset.episodes.tolist()])
    if not same:
        raise DataError(f'{mask_file}: does not match the samples of the inputs read again '
                        f'({len(mask["kept"])} rows, {len(dataset)} samples); the input bags '
                        'changed since the curation')
    return dataset, mask['kept']


def load(src, state_names=DEFAULT_STATE, action_names=DEFAULT_ACTION, source=None):
    """``(dataset, keep)`` of a curation output folder or of bags (see the module docstring)."""
    # Imported here: the command line's help reads this module's choices without them.
    from umanip_ros.core.data import bag_reader
    from umanip_ros.core.robot import iiwa7
    src = Path(src)
    source = source or iiwa7.bag_source()
    if (src / REPORT).is_file():
        return _from_curation(src, source)
    dataset = bag_reader.read_dataset([src], state_names, action_names, source=source)
    return dataset, np.ones(len(dataset), dtype=bool)


def export(src, out, fmt='lerobot', fps=DEFAULT_FPS, episodes='kept', task=DEFAULT_TASK,
           state_names=DEFAULT_STATE, action_names=DEFAULT_ACTION, source=None, log=None):
    """Export ``src`` into the new or empty folder ``out``; returns a summary dict.

    Parameters
    ----------
    src : path
        A curation output folder, a bag, or a folder of bags.
    out : path
    fmt : str
        ``'lerobot'`` or ``'robomimic'``.
    fps : int
        Frames per second of the export.
    episodes : str
        LeRobot only: ``'kept'`` (default) or ``'whole'`` (with the ``keep`` feature).
    task : str
        LeRobot's task of every episode.
    state_names, action_names : sequence of str
        For bags; a curation output uses its own.
    source : BagSource, optional
        Topics of bags (a curation output uses its own).
    log : callable, optional
        ``log(str)``, one line per stage.
    """
    log = log or (lambda line: None)
    checks.one_of(fmt, 'format', FORMATS)
    checks.one_of(episodes, 'episodes', LEROBOT_EPISODES)
    fps = checks.integer(fps, 'fps', low=1)
    dataset, keep = load(src, state_names, action_names, source)
    log(f'read {len(dataset)} samples ({int(keep.sum())} kept) in {dataset.n_episodes} '
        f'demonstrations from {src}')
    out = prepare_output(out, [src, *dataset.sources])
    mode = 'runs' if fmt == 'robomimic' else episodes
    cut = frames.episodes(dataset, keep, fps, mode)
    summary = {'format': fmt, 'fps': fps, 'episodes': len(cut),
               'frames': int(sum(len(e) for e in cut)), 'samples': len(dataset),
               'kept_samples': int(keep.sum()), 'out': str(out)}
    if fmt == 'lerobot':
        lerobot.write_lerobot(out, cut, fps, dataset.state_names, dataset.action_names, task,
                              keep_feature=episodes == 'whole')
    else:
        path = out / robomimic.FILE_NAME
        summary.update(robomimic.write_robomimic(path, cut, fps, dataset.state_names,
                                                 dataset.action_names), file=str(path))
    log(f'wrote {summary["episodes"]} episodes, {summary["frames"]} frames at {fps} fps to '
        f'{out}')
    return summary
