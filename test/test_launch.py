"""The launch files, as far as a machine without the launch packages allows.

``launch``, ``launch_ros`` and ``ament_index_python`` are no wheels, so each file is imported
against stand-ins that record what the file builds; its ``generate_launch_description()`` runs
(an ``OpaqueFunction`` too, with the declared defaults), and every node it starts is checked: an
executable of ours is one of ``setup.py``'s console scripts, one of another package is one that
package has (``EXTERNAL``), every parameter file exists and holds the parameters of the node it
is given to, and the real-robot file starts the driver with the twist controller.
"""

import importlib.util
import sys
import types
from pathlib import Path

import pytest
import yaml

from test_package import console_scripts
from umanip_ros.core import paths

LAUNCH_DIR = paths.share_dir() / 'launch'
#: Executables of other packages that our launch files start (facts: the spacenav driver's).
EXTERNAL = {'spacenav': {'spacenav_node'}}
#: Launch files of other packages that ours include, with the arguments they must get.
INCLUDED = {('lbr_bringup', 'hardware.launch.py'): {'ctrl': 'twist_controller',
                                                    'model': 'iiwa7'}}
FAKE_SHARE = Path('/opt/ros/jazzy/share')


class Recorded:
    """What a launch file built: the class name, the arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class LaunchConfiguration(Recorded):
    def perform(self, context):
        return context[self.args[0]]


def _share(package):
    return str(paths.share_dir() if package == 'umanip_ros' else FAKE_SHARE / package)


def _fake_modules():
    classes = {'LaunchConfiguration': LaunchConfiguration}

    def attribute(name):
        if name.startswith('__'):
            raise AttributeError(name)
        return classes.setdefault(name, type(name, (Recorded,), {}))

    modules = {}
    for name in ('launch', 'launch.actions', 'launch.conditions', 'launch.substitutions',
                 'launch.launch_description_sources', 'launch_ros', 'launch_ros.actions',
                 'launch_ros.parameter_descriptions', 'launch_ros.substitutions',
                 'ament_index_python', 'ament_index_python.packages'):
        module = types.ModuleType(name)
        module.__getattr__ = attribute
        modules[name] = module
    modules['ament_index_python.packages'].get_package_share_directory = _share
    return modules


def _load(path, monkeypatch):
    for name, module in _fake_modules().items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location(path.stem.replace('.', '_'), path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.generate_launch_description()


def _actions(description):
    """Every action of a launch description, OpaqueFunctions run with the declared defaults."""
    actions = list(description.args[0])
    context = {a.args[0]: a.kwargs.get('default_value') for a in actions
               if type(a).__name__ == 'DeclareLaunchArgument'}
    for action in list(actions):
        if type(action).__name__ == 'OpaqueFunction':
            actions += action.kwargs['function'](context)
    return actions


def _resolve(path):
    """A parameter file's path: a string, or a PathJoinSubstitution of a FindPackageShare."""
    if isinstance(path, str):
        return Path(path)
    assert type(path).__name__ == 'PathJoinSubstitution', path
    first, *rest = path.args[0]
    assert type(first).__name__ == 'FindPackageShare'
    return Path(_share(first.args[0]), *rest)


@pytest.mark.parametrize('path', sorted(LAUNCH_DIR.glob('*.launch.py')), ids=lambda p: p.name)
def test_every_node_and_parameter_file_a_launch_file_names_exists(path, monkeypatch):
    actions = _actions(_load(path, monkeypatch))
    nodes = [a for a in actions if type(a).__name__ == 'Node']
    assert nodes
    ours = console_scripts()
    for node in nodes:
        package, executable = node.kwargs['package'], node.kwargs['executable']
        if package == 'umanip_ros':
            assert executable in ours, f'{path.name}: no console script {executable}'
        else:
            assert executable in EXTERNAL.get(package, ()), f'{path.name}: {package}/{executable}'
        for params in node.kwargs.get('parameters', []):
            if isinstance(params, dict):
                continue
            file = _resolve(params)
            assert file.is_file(), f'{path.name}: {file} does not exist'
            # A parameter file applies to the node of the name it is keyed by.
            assert set(yaml.safe_load(file.read_text())) == {node.kwargs['name']}, file


def test_the_robot_launch_file_starts_the_driver_with_the_twist_controller(monkeypatch):
    actions = _actions(_load(LAUNCH_DIR / 'robot.launch.py', monkeypatch))
    includes = [a for a in actions if type(a).__name__ == 'IncludeLaunchDescription']
    assert len(includes) == 1
    source = Path(includes[0].args[0].args[0])
    package = source.relative_to(FAKE_SHARE).parts[0]
    arguments = dict(includes[0].kwargs['launch_arguments'])
    for name, value in INCLUDED[(package, source.name)].items():
        assert arguments[name] == value
    executables = {a.kwargs['executable'] for a in actions if type(a).__name__ == 'Node'}
    # No model_path given: no policy node (it would refuse to start).
    assert executables == {'spacenav_node', 'teleop_relay', 'ee_pose', 'curator'}
    relay = next(a for a in actions if getattr(a, 'kwargs', {}).get('name') == 'teleop_relay')
    assert relay.kwargs['parameters'][1]['twist_in_tip_frame'] is True


def test_the_teleop_launch_file_runs_the_real_space_mouse_driver(monkeypatch):
    actions = _actions(_load(LAUNCH_DIR / 'teleop.launch.py', monkeypatch))
    text = (LAUNCH_DIR / 'teleop.launch.py').read_text()
    assert 'ros2 run spacenav spacenav' not in text
    assert {(a.kwargs['package'], a.kwargs['executable']) for a in actions
            if type(a).__name__ == 'Node'} == {('spacenav', 'spacenav_node'),
                                               ('umanip_ros', 'teleop_relay')}
