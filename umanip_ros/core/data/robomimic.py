"""Writing a robomimic HDF5 dataset of low-dimensional frames, with h5py.

robomimic trains on ``data/demo_<i>`` groups and selects demonstrations by filter keys under
``mask/``; it cannot leave out samples inside a demonstration.  So every run of kept and every run
of removed frames is a demonstration of its own (``frames.episodes(..., mode='runs')``) and the
curation is the filter key ``curated`` (the kept runs), beside ``raw`` (all runs)::

    data                  attrs: total (frames), env_args (JSON: env_name, type, env_kwargs)
    data/demo_<i>         attrs: num_samples, kept, demonstration, bag, start_stamp_ns
      obs/state           (n, ds) the state fields; obs.attrs['names']
      next_obs/state      the state of the next frame (the last one repeated)
      actions             (n, da) the action fields
      rewards, dones      zeros; dones is 1 on the last frame
    mask/curated, mask/raw   the demo names, as robomimic's filter keys

There is no simulator of this task in robomimic, so ``env_args`` only describes the data; train
with rollouts off (``experiment.rollout.enabled = False``).
"""

import json

import numpy as np

from umanip_ros.core.errors import DataError

#: robomimic's EnvType of a gym-like environment; none is registered for this task.
ENV_TYPE = 2
FILE_NAME = 'low_dim.hdf5'


def write_robomimic(path, episodes, fps, state_names, action_names):
    """Write ``episodes`` (``mode='runs'``) into the new HDF5 file ``path``; returns the counts
    ``{'demos': ..., 'curated': ..., 'total': ...}``."""
    import h5py
    if not episodes:
        raise DataError(f'{path}: no frames to export; expected at least one episode')
    names, curated = [], []
    with h5py.File(path, 'w-') as f:
        data = f.create_group('data')
        for i, episode in enumerate(episodes):
            name = f'demo_{i}'
            demo = data.create_group(name)
            n = len(episode)
            kept = bool(episode.keep.all())
            demo.attrs.update({'num_samples': n, 'kept': kept,
                               'demonstration': episode.demonstration, 'bag': episode.source,
                               'start_stamp_ns': episode.start_ns})
            for group, states in (('obs', episode.states),
                                  ('next_obs', np.concatenate([episode.states[1:],
                                                               episode.states[-1:]]))):
                dataset = demo.create_dataset(f'{group}/state', data=states)
                dataset.attrs['names'] = list(state_names)
            demo.create_dataset('actions', data=episode.actions).attrs['names'] = \
                list(action_names)
            demo.create_dataset('rewards', data=np.zeros(n))
            dones = np.zeros(n, dtype=np.int64)
            dones[-1] = 1
            demo.create_dataset('dones', data=dones)
            names.append(name)
            if kept:
                curated.append(name)
        total = sum(len(e) for e in episodes)
        data.attrs['total'] = total
        data.attrs['env_args'] = json.dumps({
            'env_name': 'umanip_ros', 'type': ENV_TYPE,
            'env_kwargs': {'robot': 'kuka_lbr_iiwa7', 'fps': int(fps),
                           'state_names': list(state_names),
                           'action_names': list(action_names)}})
        f.create_dataset('mask/raw', data=np.array(names, dtype='S'))
        f.create_dataset('mask/curated', data=np.array(curated, dtype='S'))
    return {'demos': len(names), 'curated': len(curated), 'total': total}
