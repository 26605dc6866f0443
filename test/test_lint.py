"""flake8 at 99 columns over setup.py, the package, the tests and the scripts (ROS lint style).

The settings (line length, excluded folders) live in ``setup.cfg``'s ``[flake8]`` section, so
``make lint`` and this test report the same problems.
"""

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_flake8_clean():
    names = ('setup.py', 'umanip_ros', 'test', 'scripts')
    targets = [name for name in names if (REPO / name).exists()]
    result = subprocess.run(
        [sys.executable, '-m', 'flake8', '--config', str(REPO / 'setup.cfg'), *targets],
        cwd=REPO, capture_output=True, text=True)
    assert result.returncode in (0, 1), f'flake8 did not run:\n{result.stderr}'
    problems = result.stdout.strip().splitlines()
    if problems:
        pytest.fail(f'{len(problems)} flake8 problems:\n' + '\n'.join(problems), pytrace=False)
