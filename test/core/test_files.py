"""The output-folder guard, the data_root sandbox, fresh job folders and atomic JSON."""

import json

import pytest

from umanip_ros.core.errors import ConfigError
from umanip_ros.core.files import inside_root, new_folder, prepare_output, write_json


def test_prepare_output_makes_a_new_or_empty_folder_only(tmp_path):
    out = prepare_output(tmp_path / 'a' / 'out')
    assert out.is_dir() and prepare_output(out) == out           # empty: fine
    (out / 'x').write_text('x')
    with pytest.raises(ConfigError, match='not empty; pass --force'):
        prepare_output(out, hint='pass --force')
    assert prepare_output(out, replace=True) == out and not any(out.iterdir())


@pytest.mark.parametrize('out', ['session', 'session/out', '.'])
def test_prepare_output_never_overlaps_an_input(tmp_path, out):
    (tmp_path / 'session').mkdir()
    with pytest.raises(ConfigError, match='overlaps the input'):
        prepare_output(tmp_path / out, inputs=[tmp_path / 'session'])


def test_inside_root_resolves_and_refuses_what_leaves_the_root(tmp_path):
    (tmp_path / 'bags').mkdir()
    assert inside_root(tmp_path, 'bags', 'bag_path') == tmp_path / 'bags'
    (tmp_path / 'escape').symlink_to('/usr')
    for value in ('/etc', '../x', 'escape'):
        with pytest.raises(ConfigError, match="parameter 'bag_path'.*outside data_root"):
            inside_root(tmp_path, value, 'bag_path')


def test_new_folders_never_collide_and_json_is_written_whole(tmp_path):
    first = new_folder(tmp_path, 'session_1', now=0)
    first.mkdir()
    second = new_folder(tmp_path, 'session_1', now=0)
    assert second != first and second.name.startswith(first.name)
    path = write_json(tmp_path / 'r.json', {'a': [1, 2]})
    assert json.loads(path.read_text()) == {'a': [1, 2]} and not list(tmp_path.glob('*.tmp'))
