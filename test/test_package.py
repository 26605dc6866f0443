"""The package builds with ``colcon build`` and installs where ``ros2 run`` looks.

The source is copied into a scratch workspace (only what a clone would hold), built with the
colcon from the virtualenv, and the install tree is checked against ``setup.py``'s own lists:
every executable in ``lib/umanip_ros/``, the ament index marker, ``package.xml`` and every
file of ``config/`` (``launch/``, ``urdf/`` too) in ``share/umanip_ros/``, every module in
``site-packages``.  ``package.xml`` is checked for format 3, the ament_python build type and
its dependencies.
"""

import ast
import configparser
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = 'umanip_ros'
# Never part of a package's source: local environments, colcon output, caches.
NOT_SOURCE = {'.git', '.venv', 'build', 'install', 'log', '__pycache__', '.pytest_cache'}
DATA_FOLDERS = ('config', 'launch', 'urdf')

EXEC_DEPENDS = {
    'rclpy', 'geometry_msgs', 'sensor_msgs', 'std_msgs', 'std_srvs', 'rosgraph_msgs',
    'visualization_msgs',
    'python3-torch', 'python3-sklearn', 'python3-scipy', 'python3-numpy', 'python3-yaml',
    'python3-matplotlib', 'python3-pybullet-pip', 'python3-rosbags-pip', 'python3-safetensors-pip',
}


def console_scripts():
    """``setup.py``'s ``CONSOLE_SCRIPTS`` as {name: 'module:function'}, read without running it."""
    tree = ast.parse((REPO / 'setup.py').read_text(), filename='setup.py')
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == 'CONSOLE_SCRIPTS' for t in node.targets):
            lines = ast.literal_eval(node.value)
            return dict((s.strip() for s in line.split('=', 1)) for line in lines)
    raise AssertionError('setup.py defines no CONSOLE_SCRIPTS list')


def source_files():
    """Files of the checkout relative to it: git's view (tracked + not ignored) if available."""
    if shutil.which('git') and (REPO / '.git').exists():
        listed = subprocess.run(
            ['git', 'ls-files', '-z', '--cached', '--others', '--exclude-standard'],
            cwd=REPO, capture_output=True, check=True).stdout.decode().split('\0')
        files = [Path(p) for p in listed if p and (REPO / p).is_file()]
    else:
        files = [p.relative_to(REPO) for p in REPO.rglob('*') if p.is_file()]
    return sorted(p for p in files if not NOT_SOURCE.intersection(p.parts)
                  and not any(part.endswith('.egg-info') for part in p.parts))


def colcon_command():
    beside = Path(sys.executable).with_name('colcon')
    found = str(beside) if beside.is_file() else shutil.which('colcon')
    if found is None:
        pytest.fail('colcon is not installed: run `make setup` (requirements.txt lists it)')
    return [found]


@pytest.fixture(scope='module')
def install(tmp_path_factory):
    """Build a copy of the package with colcon; returns ``install/umanip_ros``."""
    workspace = tmp_path_factory.mktemp('colcon_ws')
    src = workspace / 'src' / PACKAGE
    for rel in source_files():
        (src / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / rel, src / rel)
    env = dict(os.environ)
    # A bare colcon: no user defaults (e.g. --symlink-install) and no ROS underlay needed.
    env['COLCON_HOME'] = str(workspace / 'colcon_home')
    for name in ('AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'CMAKE_PREFIX_PATH'):
        env.pop(name, None)
    result = subprocess.run(
        [*colcon_command(), 'build', '--base-paths', 'src', '--event-handlers', 'console_direct+'],
        cwd=workspace, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, (
        f'colcon build failed ({result.returncode}):\n{result.stdout[-6000:]}\n{result.stderr}')
    return workspace / 'install' / PACKAGE


def test_executables_installed_where_ros2_run_looks(install):
    scripts = console_scripts()
    assert 'umanip' in scripts
    for name in scripts:
        exe = install / 'lib' / PACKAGE / name
        assert exe.is_file(), f'{exe} missing'
        assert os.access(exe, os.X_OK), f'{exe} is not executable'


def test_entry_points_come_from_console_scripts(install):
    (egg_info,) = install.glob('lib/python3*/site-packages/umanip_ros-*.egg-info')
    entry_points = configparser.ConfigParser(delimiters=('=',))
    entry_points.read(egg_info / 'entry_points.txt')
    installed = {k: v.strip() for k, v in entry_points['console_scripts'].items()}
    assert installed == console_scripts()


def test_ament_index_marker_and_package_xml(install):
    assert (install / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file()
    installed_xml = install / 'share' / PACKAGE / 'package.xml'
    assert installed_xml.read_bytes() == (REPO / 'package.xml').read_bytes()


def test_every_data_file_installed(install):
    share = install / 'share' / PACKAGE
    expected = [p for p in source_files() if p.parts[0] in DATA_FOLDERS]
    missing = [str(p) for p in expected if not (share / p).is_file()]
    assert not missing, f'not installed under {share}: {missing}'
    for p in expected:
        assert (share / p).read_bytes() == (REPO / p).read_bytes(), p


def test_every_module_installed(install):
    (site,) = install.glob('lib/python3*/site-packages')
    modules = [p for p in source_files() if p.parts[0] == PACKAGE and p.suffix == '.py']
    assert Path(PACKAGE, 'core', 'paths.py') in modules
    # A folder without __init__.py is skipped by find_packages: its modules would be missing.
    missing = [str(p) for p in modules if not (site / p).is_file()]
    assert not missing, f'not installed into {site}: {missing}'


def test_installed_package_finds_installed_share(install, tmp_path):
    if not any(p.parts[0] == 'config' for p in source_files()):
        pytest.skip('config/ holds no files yet')
    (site,) = install.glob('lib/python3*/site-packages')
    env = {**os.environ, 'PYTHONPATH': str(site)}
    env.pop('UMANIP_SHARE_DIR', None)
    # Run from elsewhere so that neither the checkout nor an editable install is imported.
    probe = ('import umanip_ros.core.paths as p, sys; '
             'sys.stdout.write(p.__file__ + "\\n" + str(p.config_dir()))')
    out = subprocess.run([sys.executable, '-c', probe], cwd=tmp_path, env=env,
                         capture_output=True, text=True, check=True).stdout.splitlines()
    assert Path(out[0]).is_relative_to(site)
    assert Path(out[1]) == install / 'share' / PACKAGE / 'config'


def test_package_xml_declares_ament_python_and_dependencies():
    root = ET.parse(REPO / 'package.xml').getroot()
    assert root.tag == 'package' and root.get('format') == '3'
    assert root.findtext('name') == PACKAGE
    assert root.findtext('export/build_type') == 'ament_python'
    assert root.findtext('license') == 'Apache-2.0'
    assert root.find('maintainer').get('email')
    exec_depends = {e.text for e in root.iter('exec_depend')}
    assert EXEC_DEPENDS <= exec_depends, EXEC_DEPENDS - exec_depends
    assert 'python3-pytest' in {e.text for e in root.iter('test_depend')}


def test_versions_agree():
    root = ET.parse(REPO / 'package.xml').getroot()
    setup_py = (REPO / 'setup.py').read_text()
    assert f"version='{root.findtext('version')}'" in setup_py
    init = (REPO / PACKAGE / '__init__.py').read_text()
    assert f"__version__ = '{root.findtext('version')}'" in init
