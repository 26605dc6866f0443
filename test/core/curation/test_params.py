"""The curation defaults live in CurationParams; config/curator.yaml must agree with them."""

import pytest
import yaml

from umanip_ros.core import paths
from umanip_ros.core.curation.params import PAPER_TAU, CurationParams
from umanip_ros.core.data.schema import SOURCE_TOPICS
from umanip_ros.core.errors import ConfigError


def test_curator_yaml_matches_the_dataclass_defaults():
    ros = yaml.safe_load((paths.config_dir() / 'curator.yaml').read_text())
    params = ros['curator']['ros__parameters']
    defaults = CurationParams().to_dict()
    assert {k: params[k] for k in defaults} == defaults
    assert set(params) - set(defaults) == {'bag_path', 'output_dir', 'data_root',
                                           *SOURCE_TOPICS}
    assert {k: params[k] for k in SOURCE_TOPICS} == {
        k: default for k, (default, _) in SOURCE_TOPICS.items()}


def test_paper_defaults():
    p = CurationParams()
    assert (p.m, p.r, p.bandwidth, p.min_samples) == (6.0, 0.1, 0.15, 3)
    assert p.tau == 0.0 and PAPER_TAU == 0.4      # tau adapts unless set; the paper's is 0.4


@pytest.mark.parametrize('values, name', [({'tau': -1}, 'tau'), ({'m': 'six'}, 'm'),
                                          ({'variant': 'x'}, 'variant'),
                                          ({'min_samples': 0}, 'min_samples'),
                                          ({'state_names': []}, 'state_names'),
                                          ({'colour': 1}, 'colour')])
def test_bad_parameters_are_named(values, name):
    with pytest.raises(ConfigError, match=name):
        CurationParams.from_dict({**CurationParams().to_dict(), **values})


def test_every_parameter_is_described_and_the_defaults_are_the_dataclass():
    from umanip_ros.core.curation.params import DEFAULTS, DESCRIPTIONS
    assert list(DESCRIPTIONS) == list(CurationParams().to_dict())
    assert DEFAULTS.to_dict() == CurationParams().to_dict()
