"""End to end: ``umanip demo``, shortened, over real DDS, in child processes and in one.

One scenario, three demonstrations recorded through the relay, the curator's service, three
policies driven by the policy node for two trials each.  Checks what the demo promises: a line
per demonstration and per trial, the table, ``results.json`` of the documented shape whose
counts add up, the bags, the curation report's plots and the trials' plot, and no traceback
anywhere (the console, the node logs).  Also, fast: the demo's parameter quoting for child
processes and its DDS environment.
"""

import json
import os
import subprocess
import sys
import threading
from types import SimpleNamespace

import numpy as np
import pytest

from umanip_ros import demo
from umanip_ros.core.errors import ConfigError, UmanipError
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.demo import graph, phases

SCENARIO = 'one_obstacle'
DEMOS = 3
TRIALS = 2
POLICIES = ('raw', 'curated', 'mdn')


def test_parameters_survive_the_command_line():
    # YAML would read a bare y as true, and 1.0 as a double where a string is meant.
    assert graph._ros_value(['x', 'y']) == '["x", "y"]'
    assert graph._ros_value('1.0') == '"1.0"' and graph._ros_value('') == '""'
    assert graph._ros_value(True) == 'true' and graph._ros_value(0.4) == '0.4'
    assert graph._ros_value(3) == '3'


def test_the_demo_sets_its_own_domain(monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', '0')
    monkeypatch.delenv('ROS_AUTOMATIC_DISCOVERY_RANGE', raising=False)
    assert demo.set_ros_environment(42) == 42
    assert os.environ['ROS_DOMAIN_ID'] == '42'
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert demo.set_ros_environment() in demo.DOMAIN_IDS
    with pytest.raises(ConfigError, match='--domain-id'):
        demo.set_ros_environment(300)


class _NoPoses:
    """A watcher that answers every call and sees no pose: the arm never reaches the start."""

    def __init__(self):
        self.lock = threading.Lock()
        self.xy, self.pose_s, self.trial = None, -1.0, None

    def enable(self, node, on):
        pass

    def set_parameters(self, node, **values):
        pass

    def trigger(self, name, timeout_s=None):
        return SimpleNamespace(success=True, message='')

    def now_s(self):
        return self.pose_s


def test_a_trial_that_never_starts_says_what_the_watcher_saw(monkeypatch):
    monkeypatch.setattr(phases, 'CALL_TIMEOUT_S', 0.05)
    alive = SimpleNamespace(check_alive=lambda: None)
    watcher = _NoPoses()
    start = np.array([0.5, -0.18])
    with pytest.raises(UmanipError, match='the arm at the start .*: nothing after 0.05 s of '
                                          'wall time; no pose on /lbr/state/pose has come'):
        phases._run_trial(watcher, alive, load_scenario(SCENARIO), start, '[t]')
    watcher.xy, watcher.pose_s = np.array([0.6, 0.0]), 3.0
    with pytest.raises(UmanipError, match=r'the latest pose: \[0.6 0. \] at sim time 3.00 s, '
                                          r'the reset at 3.00 s'):
        phases._run_trial(watcher, alive, load_scenario(SCENARIO), start, '[t]')


@pytest.mark.slow
@pytest.mark.parametrize('mode', ['--processes', '--embedded'])
def test_shortened_demo(tmp_path, mode):
    out = tmp_path / 'demo'
    env = os.environ.copy()
    env['MPLBACKEND'] = 'Agg'
    cmd = [sys.executable, '-m', 'umanip_ros.cli', 'demo', mode,
           '--scenario', SCENARIO, '--demos', str(DEMOS), '--trials', str(TRIALS),
           '--out', str(out), '--domain-id', os.environ['ROS_DOMAIN_ID']]
    try:
        proc = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True, timeout=240)
    except subprocess.TimeoutExpired as err:
        pytest.fail(f'the demo did not finish in 240 s:\n{(err.stdout or b"")[-4000:]}')
    text = proc.stdout
    assert proc.returncode == 0, text[-4000:]
    print(text[-2500:])
    # A clean run prints no traceback: not on the console (the demo, the curator), not in the
    # log of any node (a node process that did not stop cleanly).
    for where, output in [('the output', text)] + sorted(
            (str(log), log.read_text(errors='replace')) for log in out.rglob('*.log')):
        assert 'Traceback' not in output, \
            f'a traceback in {where}:\n{output[output.index("Traceback"):][:3000]}'

    # Progress: a line per demonstration and per trial, the training ETA, the table.
    for i in range(1, DEMOS + 1):
        assert f'[{SCENARIO}] demonstration {i}/{DEMOS}:' in text
    for name in POLICIES:
        for k in range(1, TRIALS + 1):
            assert f'{name:8s} trial {k:2d}/{TRIALS}:' in text
    assert 's left' in text     # the curator's training progress
    assert f'[{SCENARIO}] mdn trained in the background in' in text
    assert 'clusters:' in text and str(out / 'results.json') in text
    # The coach beside the relay: its feedback in the log, its last report in the results,
    # the same decision as the curator's on the same bags.
    assert f'[{SCENARIO}] coach (' in text
    assert f'[{SCENARIO}] coach agrees with the curator' in text

    results = json.loads((out / 'results.json').read_text())
    entry = results['scenarios'][SCENARIO]
    assert results['mode'].endswith('separate processes' if mode == '--processes'
                                    else 'one process')
    assert results['domain_id'] == int(os.environ['ROS_DOMAIN_ID'])
    assert entry['demonstrations'] == DEMOS
    assert isinstance(entry['clusters'], int) and isinstance(entry['removed'], int)
    assert 0 <= entry['removed'] < entry['samples']
    coach = entry['coach']
    assert len(coach['bags']) == DEMOS and coach['confirmed'], coach
    assert coach['agrees_with_curator'] and coach['disagreements'] == []
    assert set(entry['policies']) == set(POLICIES)
    for name, r in entry['policies'].items():
        assert r['trials'] == TRIALS, name
        assert r['successes'] + r['collisions'] + r['timeouts'] == TRIALS, (name, r)
        assert len(r['outcomes']) == TRIALS
        # Every trial ended within the scenario's timeout of sim time.
        timeout = load_scenario(SCENARIO).evaluation.timeout_s
        assert all(0 < d <= timeout + 1e-6 for d in r['durations_s']), r['durations_s']

    session = out / SCENARIO / 'demos'
    bags = sorted(p for p in session.iterdir() if p.name != 'coach')
    assert len(bags) == DEMOS, bags
    assert all((b / 'metadata.yaml').is_file() for b in bags)
    assert (out / SCENARIO / 'trials.png').stat().st_size > 10_000
    if mode == '--processes':
        for node in ('iiwa_sim', 'ee_pose', 'scripted_teacher', 'teleop_relay'):
            assert (out / SCENARIO / 'logs' / 'record' / f'{node}.log').is_file(), node
        # One evaluation graph: the policy node took each model in turn (model_path).
        policy_log = (out / SCENARIO / 'logs' / 'evaluate' / 'policy.log').read_text()
        for name, model in entry['outputs']['models'].items():
            assert f'{model}: ' in policy_log, name
    plots = entry['outputs']['plots']
    assert plots and all(os.path.isfile(p) for p in plots)
    for name, model in entry['outputs']['models'].items():
        assert os.path.isfile(os.path.join(model, 'config.json')), name
