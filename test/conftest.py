"""Test-wide set-up that must happen before anything imports rclpy or matplotlib.

It also holds ``node_processes``, the fixture that runs nodes as processes of their own.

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
