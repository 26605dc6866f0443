"""The ``umanip`` command line: one line and status 1 for a bad input, generate and curate, and
the executable's exit."""

import json
import subprocess
import sys
from dataclasses import replace

import pytest

from umanip_ros import cli
from umanip_ros.core.data import bag_reader
from umanip_ros.core.evaluation.experiment import write_demonstration_bags
from umanip_ros.core.evaluation.pointmass import evaluate
from umanip_ros.core.policy import load_policy
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.core.teleop.teacher import generate_demonstrations


@pytest.fixture(scope='module')
def session(tmp_path_factory):
    scenario = load_scenario('one_obstacle')
    folder = tmp_path_factory.mktemp('session') / 'session_1'
    write_demonstration_bags(generate_demonstrations(scenario, n=2, seed=3), scenario, folder)
    return folder


def test_cli_reports_a_bad_input_in_one_line(tmp_path, capsys):
    assert cli.main(['curate', str(tmp_path / 'nope'), '--out', str(tmp_path / 'o')]) == 1
    err = capsys.readouterr().err
    assert err.startswith('umanip: error:') and 'nope' in err


def test_cli_rejects_a_bad_parameter(session, tmp_path, capsys):
    assert cli.main(['curate', str(session), '--out', str(tmp_path / 'o'), '--tau', '-2']) == 1
    assert 'tau' in capsys.readouterr().err


def test_cli_generate_and_curate(tmp_path, capsys):
    assert cli.main(['generate', 'two_obstacles', '--out', str(tmp_path / 's'),
                     '--demos', '4']) == 0
    assert len(bag_reader.find_bags([tmp_path / 's'])) == 4
    assert cli.main(['curate', str(tmp_path / 's'), '--out', str(tmp_path / 'c'),
                     '--variant', 'paper']) == 0
    out = capsys.readouterr()
    assert 'conflict(s) resolved' in out.out and 'steps' in out.err   # progress is shown
    assert json.loads((tmp_path / 'c' / 'report.json').read_text())['parameters'][
        'variant'] == 'paper'


def test_cli_curate_without_plots_or_raw_policy(tmp_path, monkeypatch):
    parse = cli._params
    monkeypatch.setattr(cli, '_params', lambda args: replace(
        parse(args), uncertainty_steps=100, policy_steps=100))
    assert cli.main(['generate', 'one_obstacle', '--out', str(tmp_path / 's'),
                     '--demos', '3']) == 0
    assert cli.main(['curate', str(tmp_path / 's'), '--out', str(tmp_path / 'c'),
                     '--no-plots', '--no-raw-policy']) == 0
    report = json.loads((tmp_path / 'c' / 'report.json').read_text())
    assert report['outputs']['plots'] == [] and 'policy_raw' not in report['outputs']
    assert not list((tmp_path / 'c').glob('*.png'))
    assert not (tmp_path / 'c' / 'policy_raw').exists()
    assert (tmp_path / 'c' / 'policy').is_dir()


def test_cli_generate_and_curate_a_3d_scenario(tmp_path, capsys, monkeypatch):
    # Few training steps: this checks that the third axis goes through, not the curation.
    parse = cli._params
    monkeypatch.setattr(cli, '_params', lambda args: replace(
        parse(args), uncertainty_steps=200, policy_steps=200))
    assert cli.main(['generate', 'over_or_around', '--out', str(tmp_path / 's'),
                     '--demos', '4']) == 0
    bags = bag_reader.find_bags([tmp_path / 's'])
    assert len(bags) == 4
    assert cli.main(['curate', str(tmp_path / 's'), '--out', str(tmp_path / 'c'),
                     '--state', 'x,y,z', '--action', 'vx,vy,vz']) == 0
    assert 'conflict(s) resolved' in capsys.readouterr().out
    report = json.loads((tmp_path / 'c' / 'report.json').read_text())
    assert report['parameters']['state_names'] == ['x', 'y', 'z']
    assert report['parameters']['action_names'] == ['vx', 'vy', 'vz']
    scenario = load_scenario('over_or_around')
    raw = bag_reader.read_dataset(bags, ('x', 'y', 'z'), ('vx', 'vy', 'vz'))
    assert raw.states[:, 2].max() > scenario.height + 0.07      # the teacher went over the box
    kept = bag_reader.read_dataset(bag_reader.find_bags([tmp_path / 'c' / 'bags']),
                                   ('x', 'y', 'z'), ('vx', 'vy', 'vz'))
    assert len(kept) == report['counts']['samples'] - report['counts']['removed']
    # The curated policy drives the 3-D point mass.
    for name in ('policy', 'policy_raw'):
        policy = load_policy(tmp_path / 'c' / name)
        assert policy.predict(raw.states[:5]).shape == (5, 3)
        result = evaluate(policy.predict, replace(scenario, evaluation=replace(
            scenario.evaluation, timeout_s=1.0)), n_trials=2)
        assert result.paths[0].shape[1] == 3
    assert (tmp_path / 'c' / 'vector_field.png').is_file()


def test_cli_demo_refuses_a_3d_scenario_before_it_starts(tmp_path, capsys):
    assert cli.main(['demo', '--scenario', 'over_or_around', '--out', str(tmp_path / 'd')]) == 1
    err = capsys.readouterr().err
    assert err.startswith('umanip: error:') and 'the ROS demo' in err and 'is 3-D' in err
    assert not (tmp_path / 'd').exists()


@pytest.mark.parametrize('args, status, stream, text', [
    (['scenarios'], 0, 'stdout', 'one_obstacle'),
    (['curate', 'nope', '--out', 'o'], 1, 'stderr', 'umanip: error:'),
    (['--help'], 0, 'stdout', 'usage: umanip'),
    ([], 2, 'stderr', 'usage: umanip'),
])
def test_the_executable_exits_with_the_status_after_the_exit_handlers(
        tmp_path, args, status, stream, text):
    """``cli.run`` skips the interpreter's teardown, not what a normal exit does: the atexit
    handlers run, the piped output is complete, the status is main's (argparse's for usage)."""
    marker = tmp_path / 'atexit'
    code = ('import atexit, sys\n'
            'from umanip_ros import cli\n'
            f'atexit.register(lambda: open({str(marker)!r}, "w").write("ran"))\n'
            f'sys.argv = ["umanip", *{args!r}]\n'
            'cli.run()\n'
            'raise SystemExit("run returned")\n')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          cwd=tmp_path, timeout=120)
    assert done.returncode == status, done.stderr
    assert text in getattr(done, stream)
    assert 'run returned' not in done.stderr
    assert marker.read_text() == 'ran'


HEAVY = ('torch', 'sklearn', 'scipy', 'matplotlib')


def test_the_executable_splits_its_imports_over_two_processes(session, tmp_path):
    """``umanip curate`` (two jobs): the worker that reads and resolves never imports torch,
    and this process, which trains the networks, never imports scikit-learn, scipy or
    matplotlib; the outputs are those of one process (``--jobs 1``)."""
    runs = {}
    for jobs in ('2', '1'):
        out = tmp_path / f'jobs_{jobs}'
        code = ('import sys\n'
                'from umanip_ros import cli\n'
                'from umanip_ros.core.curation import parallel\n'
                'work = parallel._work\n'
                'def spy(*args):\n'
                '    try:\n'
                '        return work(*args)\n'
                '    finally:\n'
                f'        print("worker:", [m for m in {HEAVY!r} if m in sys.modules])\n'
                'parallel._work = spy\n'
                f'cli.main(["curate", {str(session)!r}, "--out", {str(out)!r}, '
                f'"--jobs", {jobs!r}, "--no-raw-policy"])\n'
                f'print("parent:", [m for m in {HEAVY!r} if m in sys.modules])\n')
        done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, done.stderr
        report = json.loads((out / 'report.json').read_text())
        assert report['durations']['read_s'] > 0
        for key in ('durations', 'outputs', 'jobs'):
            report.pop(key)
        runs[jobs] = done.stdout, report, (out / 'keep_mask.csv').read_text()
    two, one = runs['2'][0], runs['1'][0]
    assert "worker: ['sklearn', 'scipy', 'matplotlib']" in two
    assert "parent: ['torch']" in two
    assert 'worker:' not in one and "parent: ['torch', 'sklearn', 'scipy', 'matplotlib']" in one
    assert '(in a second process)' in two and '(in a second process)' not in one
    assert runs['2'][1:] == runs['1'][1:]
