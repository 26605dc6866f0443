"""The curation job end to end on bags on disk: outputs, and the input left alone."""

import hashlib
import json

import numpy as np
import pytest

from umanip_ros.core.curation.params import CurationParams
from umanip_ros.core.curation.pipeline import curate
from umanip_ros.core.data import bag_reader
from umanip_ros.core.errors import ConfigError
from umanip_ros.core.evaluation.experiment import write_demonstration_bags
from umanip_ros.core.policy import load_policy
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.core.teleop.teacher import generate_demonstrations

SMALL = dict(uncertainty_steps=300, policy_steps=300)


@pytest.fixture(scope='module')
def session(tmp_path_factory):
    scenario = load_scenario('one_obstacle')
    demos = generate_demonstrations(scenario, n=6, seed=3)
    folder = tmp_path_factory.mktemp('session') / 'session_1'
    write_demonstration_bags(demos, scenario, folder)
    return folder


def _hashes(folder):
    return {p.relative_to(folder): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob('*')) if p.is_file()}


def test_curate_writes_everything_and_leaves_the_input_alone(session, tmp_path):
    before = _hashes(session)
    out = tmp_path / 'out'
    summary = curate([session], out, CurationParams(**SMALL))
    assert _hashes(session) == before

    report = json.loads((out / 'report.json').read_text())
    assert report['counts'] == summary['counts']
    counts = report['counts']
    assert counts['demonstrations'] == 6
    assert counts['kept'] + counts['removed'] == counts['samples']
    assert sum(d['removed'] for d in report['removed_per_demonstration']) == counts['removed']
    assert report['parameters']['tau'] == 0.0       # adapt to the data
    assert 0 < report['tau'] == pytest.approx(max(4 * report['noise_floor'], 0.15 ** 2))
    for name in ('uncertainty.png', 'clusters.png', 'vector_field.png'):
        assert (out / name).stat().st_size > 10_000
    decided = counts['resolved'] + counts['unresolved']
    assert decided >= 1 and len(list(out.glob('density_cluster_*.png'))) == decided

    kept = bag_reader.read_dataset([out / 'bags'])
    assert len(kept) == counts['kept']
    policy = load_policy(out / 'policy')
    assert policy.predict(np.array([0.7, 0.0])).shape == (2,)


def test_curate_refuses_to_write_into_its_input_or_a_full_folder(session, tmp_path):
    with pytest.raises(ConfigError, match='overlaps the input'):
        curate([session], session / 'out', CurationParams(**SMALL))
    full = tmp_path / 'full'
    full.mkdir()
    (full / 'x').write_text('x')
    with pytest.raises(ConfigError, match='not empty'):
        curate([session], full, CurationParams(**SMALL))
