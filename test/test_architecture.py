"""The package's shape: layers of the core, light imports, one home of the topic names, thin nodes.

The core is layered (a module imports its own folder or lower layers only, lazy imports inside
functions too; the base modules of layer 0 may use each other), so that nothing low depends on
anything high:

    0  errors, paths, checks, files, pacing, forked   (umanip_ros.core.<module>)
    1  data, task
    2  policy, robot
    3  curation, teleop
    4  evaluation
"""

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / 'umanip_ros'
CORE = PACKAGE / 'core'
LAYERS = {'data': 1, 'task': 1, 'policy': 2, 'robot': 2, 'curation': 3, 'teleop': 3,
          'evaluation': 4}
BASE_MODULES = {'errors', 'paths', 'checks', 'files', 'pacing', 'forked'}
NODE_FILE_LINES = 150


def _modules(folder):
    return sorted(p for p in folder.rglob('*.py') if '__pycache__' not in p.parts)


def _core_imports(tree):
    """``(line, 'umanip_ros.core.x.y')`` for every import of the core in ``tree``."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            names = [(node.lineno, node.module)]
            if node.module == 'umanip_ros.core':
                names = [(node.lineno, f'umanip_ros.core.{a.name}') for a in node.names]
        else:
            continue
        for line, name in names:
            if name.startswith('umanip_ros.core.'):
                yield line, name


def _place(dotted):
    """``(folder, layer)`` of ``umanip_ros.core.<first>...``."""
    first = dotted.split('.')[2]
    if first in BASE_MODULES:
        return first, 0
    if first not in LAYERS:
        raise AssertionError(f'{dotted}: not in the layer table; add its folder')
    return first, LAYERS[first]


def test_every_core_folder_has_a_layer():
    folders = {p.name for p in CORE.iterdir() if p.is_dir() and p.name != '__pycache__'}
    modules = {p.stem for p in CORE.glob('*.py')} - {'__init__'}
    assert folders == set(LAYERS) and modules == BASE_MODULES


def test_core_imports_point_down_only():
    wrong = []
    for path in _modules(CORE):
        rel = path.relative_to(CORE)
        if rel == Path('__init__.py'):
            continue    # the lazy public API names everything, by string
        own = 'umanip_ros.core.' + '.'.join(rel.with_suffix('').parts)
        own_folder, own_layer = _place(own)
        for line, name in _core_imports(ast.parse(path.read_text(), str(path))):
            folder, layer = _place(name)
            # The base modules (layer 0) are one layer: they may use each other.
            if folder != own_folder and layer >= own_layer and not layer == own_layer == 0:
                wrong.append(f'{path.relative_to(REPO)}:{line} imports {name} (layer {layer}, '
                             f'its own is {own_layer})')
    assert not wrong, 'imports up or sideways in the core:\n' + '\n'.join(wrong)


def test_core_never_imports_rclpy_or_messages():
    ros = ('rclpy', 'geometry_msgs', 'sensor_msgs', 'std_msgs', 'std_srvs', 'diagnostic_msgs',
           'rosgraph_msgs', 'rcl_interfaces', 'builtin_interfaces')
    wrong = []
    for path in _modules(CORE):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ''] if isinstance(node, ast.ImportFrom) else []
            wrong += [f'{path.relative_to(REPO)}:{node.lineno} {n}' for n in names
                      if n.split('.')[0] in ros]
    assert not wrong


def _docstrings(tree):
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) \
                and node.body and isinstance(node.body[0], ast.Expr) \
                and isinstance(node.body[0].value, ast.Constant):
            yield node.body[0].value


def test_topic_names_live_in_the_schema_only():
    schema = CORE / 'data' / 'schema.py'
    wrong = []
    for path in _modules(PACKAGE):
        if path == schema:
            continue
        tree = ast.parse(path.read_text(), str(path))
        docs = {id(d) for d in _docstrings(tree)}
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and \
                    id(node) not in docs and ('/lbr/' in node.value or '/spacenav/' in node.value
                                              or node.value == '/clock'):
                wrong.append(f'{path.relative_to(REPO)}:{node.lineno} {node.value!r}')
    assert not wrong, 'topic names outside data/schema.py:\n' + '\n'.join(wrong)


def test_node_files_are_thin():
    long = {str(p.relative_to(REPO)): n for p in _modules(PACKAGE / 'nodes')
            if (n := len(p.read_text().splitlines())) > NODE_FILE_LINES}
    assert not long, f'node files over {NODE_FILE_LINES} lines: {long}'


def _loaded_after(code):
    """The top-level modules loaded by ``code`` in a fresh interpreter."""
    env = {**os.environ, 'PYTHONPATH': os.pathsep.join(
        p for p in (str(REPO), os.environ.get('PYTHONPATH')) if p)}
    probe = code + '\nimport sys\nprint(" ".join({m.split(".")[0] for m in sys.modules}))'
    out = subprocess.run([sys.executable, '-c', probe], cwd=REPO, env=env, capture_output=True,
                         text=True, timeout=120, check=True).stdout
    return set(out.splitlines()[-1].split())


@pytest.mark.parametrize('heavy', ['torch', 'sklearn', 'scipy'])
def test_the_curation_defaults_import_nothing_heavy(heavy):
    assert heavy not in _loaded_after('import umanip_ros.core.curation.params')


def test_umanip_help_does_not_import_torch():
    loaded = _loaded_after('from umanip_ros import cli\n'
                           'try:\n    cli.main(["--help"])\nexcept SystemExit:\n    pass\n'
                           'try:\n    cli.main(["curate", "--help"])\nexcept SystemExit:\n'
                           '    pass')
    assert not {'torch', 'sklearn', 'scipy', 'rclpy'} & loaded


def test_the_public_api_keeps_its_names():
    import umanip_ros.core as core
    for name in ('ConflictResolver', 'BCPolicy', 'MDNPolicy', 'load_policy', 'read_dataset',
                 'AleatoricUncertainty', 'CurationParams', 'curate', 'Dataset', 'load_scenario',
                 'UmanipError', 'BagFormatError', 'ConfigError', 'DataError'):
        assert name in core.__all__ and getattr(core, name).__name__ == name
