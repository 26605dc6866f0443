"""The ``umanip`` command line: one line and status 1 for a bad input, generate and curate."""

import json

import pytest

from umanip_ros import cli
from umanip_ros.core.data import bag_reader
from umanip_ros.core.evaluation.experiment import write_demonstration_bags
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
    assert 'conflict cluster' in out.out and 'steps' in out.err   # progress is shown
    assert json.loads((tmp_path / 'c' / 'report.json').read_text())['parameters'][
        'variant'] == 'paper'
