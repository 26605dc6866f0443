"""The curation job end to end on bags on disk: outputs, and the input left alone."""

import hashlib
import json
import subprocess
import sys
import threading

import numpy as np
import pytest
from safetensors.numpy import load_file

from umanip_ros.core.curation.params import CurationParams
from umanip_ros.core.curation.pipeline import curate
from umanip_ros.core.data import bag_reader
from umanip_ros.core.errors import ConfigError
from umanip_ros.core.evaluation.experiment import write_demonstration_bags
from umanip_ros.core.policy import load_policy
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.core.teleop.teacher import generate_demonstrations

SMALL = dict(uncertainty_steps=300, policy_steps=300)


@pytest.fixture(scope='module')
def session(tmp_path_factory):
    scenario = load_scenario('one_obstacle')
    demos = generate_demonstrations(scenario, n=6, seed=3)
    folder = tmp_path_factory.mktemp('session') / 'session_1'
    write_demonstration_bags(demos, scenario, folder)
    return folder


def _hashes(folder):
    return {p.relative_to(folder): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob('*')) if p.is_file()}


def test_curate_writes_everything_and_leaves_the_input_alone(session, tmp_path):
    before = _hashes(session)
    out = tmp_path / 'out'
    summary = curate([session], out, CurationParams(**SMALL))
    assert _hashes(session) == before

    report = json.loads((out / 'report.json').read_text())
    assert report['counts'] == summary['counts']
    counts = report['counts']
    assert counts['demonstrations'] == 6
    assert counts['kept'] + counts['removed'] == counts['samples']
    assert sum(d['removed'] for d in report['removed_per_demonstration']) == counts['removed']
    assert report['parameters']['tau'] == 0.0       # adapt to the data
    assert 0 < report['tau'] == pytest.approx(max(4 * report['noise_floor'], 0.15 ** 2))
    for name in ('uncertainty.png', 'clusters.png', 'vector_field.png'):
        assert (out / name).stat().st_size > 10_000
    decided = counts['resolved'] + counts['unresolved']
    assert decided >= 1 and len(list(out.glob('density_cluster_*.png'))) == decided

    kept = bag_reader.read_dataset([out / 'bags'])
    assert len(kept) == counts['kept']
    policy = load_policy(out / 'policy')
    assert policy.predict(np.array([0.7, 0.0])).shape == (2,)


def test_curate_refuses_to_write_into_its_input_or_a_full_folder(session, tmp_path):
    with pytest.raises(ConfigError, match='overlaps the input'):
        curate([session], session / 'out', CurationParams(**SMALL))
    full = tmp_path / 'full'
    full.mkdir()
    (full / 'x').write_text('x')
    with pytest.raises(ConfigError, match='not empty'):
        curate([session], full, CurationParams(**SMALL))


def _curate_in_a_fresh_interpreter(session, out, options):
    """``curate(jobs=2, <options>)`` in a new interpreter, which has one thread, so that the fork
    happens whatever threads earlier tests left in this one; returns the report and stdout."""
    code = ('from umanip_ros.core.curation.params import CurationParams\n'
            'from umanip_ros.core.curation.pipeline import curate\n'
            f'curate([{str(session)!r}], {str(out)!r}, CurationParams(**{SMALL!r}), jobs=2, '
            f'{options})\n')
    run = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr
    return json.loads((out / 'report.json').read_text()), run.stdout


def test_two_processes_refuse_a_full_folder_and_leave_no_process_behind(session, tmp_path):
    full = tmp_path / 'full'
    full.mkdir()
    (full / 'x').write_text('x')
    code = ('import multiprocessing\n'
            'from umanip_ros.core.curation.params import CurationParams\n'
            'from umanip_ros.core.curation.pipeline import curate\n'
            'try:\n'
            f'    curate([{str(session)!r}], {str(full)!r}, CurationParams(), jobs=2)\n'
            'except Exception as err:\n'
            '    print(type(err).__name__, err)\n'
            'print("left:", multiprocessing.active_children())\n')
    run = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr
    assert 'ConfigError' in run.stdout and 'not empty' in run.stdout
    assert 'left: []' in run.stdout
    assert [p.name for p in full.iterdir()] == ['x']


def test_two_processes_give_the_outputs_of_one(session, tmp_path):
    """``jobs=2`` (reading, resolving and the figures in a forked worker, the comparison policy
    in a third process) writes what ``jobs=1`` writes."""
    lines = []
    one = curate([session], tmp_path / 'one', CurationParams(**SMALL), jobs=1,
                 log=lines.append)
    two, stdout = _curate_in_a_fresh_interpreter(session, tmp_path / 'two', 'log=print')
    assert 'second process' in stdout
    # The worker's lines (clusters, passes) reach the log of this process, in order.
    told = [line for line in lines if line.startswith(('cluster', 'pass', 'tau'))]
    assert len(told) >= 3
    assert [line for line in stdout.splitlines() if line.startswith(('cluster', 'pass', 'tau'))
            ] == told
    assert (one['jobs'], two['jobs']) == (1, 2)
    assert set(one['durations']) == set(two['durations'])
    for summary in (one, two):
        for key in ('durations', 'outputs', 'jobs'):
            summary.pop(key)
    assert json.loads(json.dumps(one)) == two
    assert ((tmp_path / 'one' / 'keep_mask.csv').read_text()
            == (tmp_path / 'two' / 'keep_mask.csv').read_text())
    for name in ('policy', 'policy_raw'):
        a, b = (load_file(tmp_path / run_ / name / 'weights.safetensors')
                for run_ in ('one', 'two'))
        assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    assert ({p.name for p in (tmp_path / 'one').glob('*.png')}
            == {p.name for p in (tmp_path / 'two').glob('*.png')})
    assert _hashes(tmp_path / 'one' / 'bags') == _hashes(tmp_path / 'two' / 'bags')


def test_two_processes_where_a_fork_is_unsafe_run_in_one(session, tmp_path):
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    lines = []
    try:
        summary = curate([session], tmp_path / 'out', CurationParams(**SMALL), jobs=2,
                         log=lines.append)
    finally:
        stop.set()
        thread.join()
    assert summary['jobs'] == 1
    assert any('running in one process' in line for line in lines)
    assert (tmp_path / 'out' / 'vector_field.png').is_file()


@pytest.mark.parametrize('train_raw, plots', [(False, True), (True, False)])
def test_two_processes_with_one_half_left_out(session, tmp_path, train_raw, plots):
    report, _ = _curate_in_a_fresh_interpreter(session, tmp_path / 'out',
                                               f'train_raw={train_raw}, plots={plots}')
    assert report['jobs'] == 2
    assert (tmp_path / 'out' / 'policy_raw').is_dir() == train_raw
    assert (tmp_path / 'out' / 'vector_field.png').is_file() == plots
    assert ('train_raw_policy_s' in report['durations']) == train_raw
    assert ('plots_s' in report['durations']) == plots
