"""Test-wide set-up that must happen before anything imports rclpy or matplotlib.

It also holds ``node_processes``, the fixture that runs nodes as processes of their own, and the
toy demonstrations every tier uses: ``make_waypoint_demos`` (arrays), ``around`` (the routes past
an obstacle at the origin) and ``toy_bags`` (the same written as bags of the bag schema).

DDS discovery is kept on the loopback interface and every pytest run gets its own
``ROS_DOMAIN_ID``, so that concurrent runs on one machine (two developers, CI jobs) never see
each other's nodes.  Processes the tests start inherit both.  Plots render off-screen.  When the
package is not installed (a bare checkout), the checkout is put on ``sys.path`` and
``PYTHONPATH``.
"""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]

# Fast DDS maps domain d to UDP ports 7400 + 250 * d + ...; ids up to 101 stay below Linux's
# ephemeral range (32768-60999), 215-232 lie above it, 233 and up overflow port 65535.
# Domain 0 is everyone's default, so it is left out.
DOMAIN_IDS = [*range(1, 102), *range(215, 233)]


def _run_domain_id(pid):
    """A domain id for this run, taken from the process id."""
    return DOMAIN_IDS[pid % len(DOMAIN_IDS)]


os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
# UMANIP_TEST_DOMAIN_ID pins the id, e.g. for a developer who runs DDS tests beside others.
os.environ['ROS_DOMAIN_ID'] = os.environ.get('UMANIP_TEST_DOMAIN_ID') or str(
    _run_domain_id(os.getpid()))
os.environ['MPLBACKEND'] = 'Agg'

if importlib.util.find_spec('umanip_ros') is None:
    sys.path.insert(0, str(REPO))
    os.environ['PYTHONPATH'] = os.pathsep.join(
        p for p in (str(REPO), os.environ.get('PYTHONPATH')) if p)


def pytest_configure(config):
    config.addinivalue_line(
        'markers', 'slow: takes more than a few seconds (deselect with -m "not slow")')


def pytest_report_header(config):
    return (f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")


def ros_args(params):
    """``--ros-args -p name:=value ...`` for a dict of parameters (YAML-style values)."""
    args = ['--ros-args']
    for name, value in params.items():
        if isinstance(value, bool):
            text = 'true' if value else 'false'
        elif isinstance(value, (list, tuple)):
            text = '[' + ','.join(repr(float(v)) for v in value) + ']'
        else:
            text = str(value)
        args += ['-p', f'{name}:={text}']
    return args


@pytest.fixture
def node_processes(tmp_path):
    """Factory starting ``python -m <module>`` node processes; all terminated afterwards.

    ``start(module, params)`` returns the ``Popen``; its output goes to a log file in
    ``tmp_path``, whose text ``proc.read_log()`` returns (for assertion messages).
    """
    procs = []

    def start(module, params=None):
        log = open(tmp_path / f'{module.rsplit(".", 1)[-1]}.log', 'w')
        proc = subprocess.Popen([sys.executable, '-m', module, *ros_args(params or {})],
                                stdout=log, stderr=subprocess.STDOUT, env=os.environ.copy())
        proc.read_log = lambda: Path(log.name).read_text()
        procs.append((proc, log))
        return proc

    yield start
    for proc, _ in procs:
        if proc.poll() is None:
            proc.terminate()
    for proc, log in procs:
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()


# ----------------------------------------------------------------------------- toy demonstrations

def waypoint_demos(routes, seed=0, dt=0.02, speed=0.6, noise=0.03, start=(0.9, 0.0),
                   spread=0.08):
    """Toy demonstrations, one per list of waypoints in ``routes``, from a start near ``start``.

    Each steers straight at its next waypoint with a little action noise.  Returns states,
    actions and episodes.
    """
    rng = np.random.default_rng(seed)
    states, actions, episodes = [], [], []
    for e, waypoints in enumerate(routes):
        p = np.array([start[0], start[1] + rng.uniform(-spread, spread)])
        waypoints = [np.asarray(w, dtype=np.float64) for w in waypoints]
        w = 0
        while w < len(waypoints):
            d = waypoints[w] - p
            if np.linalg.norm(d) < 0.05:
                w += 1
                continue
            v = speed * d / np.linalg.norm(d) + rng.normal(0.0, noise, 2)
            states.append(p.copy())
            actions.append(v)
            episodes.append(e)
            p = p + v * dt
    return np.array(states), np.array(actions), np.array(episodes)


def around(side, height=0.5):
    """The waypoints past an obstacle at the origin, above (side 1) or below (-1)."""
    return [(0.4, height * side), (-0.3, height * side), (-0.8, 0.0)]


@pytest.fixture
def make_waypoint_demos():
    return waypoint_demos


@pytest.fixture(name='around')
def around_fixture():
    return around


#: The plane of the toy bags: the toy coordinates are metres at this height, tool down.
TOY_HEIGHT = 0.55


@pytest.fixture
def toy_bags():
    """``toy_bags(folder, sides, seed=0, first=0)``: one bag per toy demonstration past the
    obstacle (side 1 above, -1 below), ``folder/demo_NNN`` from ``first``; returns the paths.

    The bags are written elsewhere and moved in, as the relay does, so a watcher of ``folder``
    only ever sees complete ones.
    """
    from umanip_ros.core.data.bag_writer import write_demonstration
    from umanip_ros.core.data.schema import TOOL_DOWN_QUAT

    def write(folder, sides, seed=0, first=0):
        folder = Path(folder)
        states, actions, episodes = waypoint_demos([around(k) for k in sides], seed=seed)
        stage = folder.parent / f'.{folder.name}_staging'
        stage.mkdir(parents=True, exist_ok=True)
        folder.mkdir(parents=True, exist_ok=True)
        paths = []
        for e in range(len(sides)):
            rows = episodes == e
            n = int(rows.sum())
            poses = np.zeros((n, 7))
            poses[:, :2], poses[:, 2], poses[:, 3:] = states[rows], TOY_HEIGHT, TOOL_DOWN_QUAT
            commands = np.zeros((n, 6))
            commands[:, :2] = actions[rows]
            stamps = 1_700_000_000 * 10 ** 9 + (e * 100 + np.arange(n)) * 20_000_000
            name = f'demo_{first + e:03d}'
            write_demonstration(stage / name, stamps, poses, commands)
            os.rename(stage / name, folder / name)
            paths.append(folder / name)
        return paths
    return write
