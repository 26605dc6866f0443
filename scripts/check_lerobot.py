"""Check a LeRobot export with LeRobot itself: every frame must load and match the files.

lerobot (0.7.1) needs Python >= 3.12 and the ROS 2 Jazzy wheels of this package need 3.11, so
the check runs lerobot in a venv of its own::

    .venv/bin/python scripts/check_lerobot.py DATASET_DIR     # check an export
    .venv/bin/python scripts/check_lerobot.py --build-only    # just create the venv

It finds a Python 3.12 (``python3.12`` on PATH, else pyenv's), creates the venv once in
``$UMANIP_LEROBOT_VENV`` (default ``~/.cache/umanip_ros/lerobot-0.7.1-py3.12``, outside the
checkout so that a fresh clone on the same machine reuses it) with ``torch==2.13.0
lerobot[dataset]==0.7.1``, then loads the dataset with ``LeRobotDataset('local/NAME',
root=DATASET_DIR)`` offline (``HF_HUB_OFFLINE=1``), reads every frame and compares it with the
data files as pyarrow reads them.  It prints one JSON line and exits 0 when every frame matches,
1 when one does not, 2 when no Python 3.12 is found.

On PyPI torch 2.13.0 for Python 3.12 is the CUDA build (there is no CPU wheel there for it):
about 1.3 GB are downloaded (torch 527 MB, cuDNN 366 MB, NCCL 206 MB, triton 198 MB, ...), the
venv takes about 5.5 GB and four minutes to build on a 2-core machine.  A lock file keeps two
runs from building it at once; a half-built venv is never used (it is renamed into place last).
"""

import argparse
import fcntl
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

PINS = ('torch==2.13.0', 'lerobot[dataset]==0.7.1')
DEFAULT_VENV = Path.home() / '.cache' / 'umanip_ros' / 'lerobot-0.7.1-py3.12'
STAMP = 'umanip-pins.txt'

CHECK = r'''
import json, sys
from pathlib import Path
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from lerobot.datasets.lerobot_dataset import LeRobotDataset

root = Path(sys.argv[1])
info = json.loads((root / 'meta' / 'info.json').read_text())
ds = LeRobotDataset('local/' + root.name, root=root)
table = pa.concat_tables([pq.read_table(p) for p in sorted((root / 'data').glob('*/*.parquet'))])
columns = {name: table[name].to_pylist() for name in table.column_names}
task_table = pq.read_table(root / 'meta' / 'tasks.parquet').to_pylist()
tasks = {row['task_index']: row['task'] for row in task_table}
keys = [k for k in info['features'] if k in columns]
bad = []
for i in range(len(ds)):
    item = ds[i]
    for key in keys:
        got = np.asarray(item[key].numpy(), dtype=np.float64).reshape(-1)
        want = np.asarray(columns[key][i], dtype=np.float64).reshape(-1)
        if got.shape != want.shape or not np.allclose(got, want, rtol=0, atol=1e-6):
            bad.append((i, key, got.tolist(), want.tolist()))
    if item['task'] != tasks[int(columns['task_index'][i])]:
        bad.append((i, 'task', item['task'], tasks))
print(json.dumps({'lerobot': __import__('lerobot').__version__, 'frames': len(ds),
                  'episodes': ds.num_episodes, 'fps': ds.fps, 'rows': table.num_rows,
                  'task': ds[0]['task'] if len(ds) else None, 'mismatches': len(bad),
                  'first_mismatch': bad[0] if bad else None}))
'''


def find_python312():
    """A Python 3.12 interpreter, or None."""
    candidates = [shutil.which('python3.12')]
    pyenv_root = Path(os.environ.get('PYENV_ROOT', Path.home() / '.pyenv'))
    candidates += sorted(str(p) for p in pyenv_root.glob('versions/3.12*/bin/python3.12'))
    for candidate in filter(None, candidates):
        try:
            out = subprocess.run([candidate, '-c', 'import sys; print(sys.version_info[:2])'],
                                 capture_output=True, text=True, timeout=60)
        except (OSError, subprocess.TimeoutExpired):
            continue
        if out.returncode == 0 and out.stdout.strip() == '(3, 12)':
            return candidate
    return None


def venv_path():
    return Path(os.environ.get('UMANIP_LEROBOT_VENV') or DEFAULT_VENV)


def ensure_venv(venv, python, log=print):
    """The venv's python, building the venv first if it is missing or of other pins."""
    venv = Path(venv)
    pins = '\n'.join(PINS) + '\n'
    venv.parent.mkdir(parents=True, exist_ok=True)
    with open(venv.parent / f'{venv.name}.lock', 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        stamp = venv / STAMP
        if not (stamp.is_file() and stamp.read_text() == pins):
            building = venv.with_name(venv.name + '.building')
            shutil.rmtree(building, ignore_errors=True)
            log(f'building the lerobot venv in {venv} (a few minutes, once)')
            subprocess.run([python, '-m', 'venv', str(building)], check=True)
            subprocess.run([str(building / 'bin' / 'python'), '-m', 'pip', 'install', '-q',
                            *PINS], check=True)
            (building / STAMP).write_text(pins)
            shutil.rmtree(venv, ignore_errors=True)
            # Only the venv's python is run, which works from the new path.
            building.rename(venv)
    return venv / 'bin' / 'python'


def check(dataset, venv_python, timeout_s=600):
    """Run the check in the lerobot venv; returns its JSON result (raises on a crash)."""
    env = {**os.environ, 'HF_HUB_OFFLINE': '1', 'HF_DATASETS_OFFLINE': '1'}
    env.pop('PYTHONPATH', None)
    out = subprocess.run([str(venv_python), '-c', CHECK, str(Path(dataset).resolve())],
                         capture_output=True, text=True, env=env, timeout=timeout_s)
    if out.returncode != 0:
        raise RuntimeError(f'LeRobotDataset failed on {dataset}:\n{out.stderr[-4000:]}')
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('dataset', nargs='?', help='a LeRobot dataset folder (umanip export)')
    parser.add_argument('--venv', type=Path, default=None, help=f'default {DEFAULT_VENV}')
    parser.add_argument('--python', help='a Python 3.12 (default: found on PATH or in pyenv)')
    parser.add_argument('--build-only', action='store_true', help='only create the venv')
    args = parser.parse_args(argv)
    python = args.python or find_python312()
    if python is None:
        print(json.dumps({'skipped': 'no Python 3.12 found (python3.12 on PATH or pyenv)'}))
        return 2
    venv_python = ensure_venv(args.venv or venv_path(), python,
                              log=lambda line: print(line, file=sys.stderr))
    if args.build_only or not args.dataset:
        return 0
    result = check(args.dataset, venv_python)
    print(json.dumps(result))
    return 0 if result['mismatches'] == 0 and result['frames'] == result['rows'] else 1


if __name__ == '__main__':
    sys.exit(main())
