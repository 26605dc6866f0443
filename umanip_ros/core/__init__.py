"""The ROS-free core of umanip_ros: data, models and the curation algorithm on numpy arrays.

``from umanip_ros.core import ConflictResolver`` (and the other names below) works; they are
imported on first use, so that a node that needs only the kinematics or a saved policy does not
pay for importing torch and scikit-learn.
"""

import importlib

_EXPORTS = {
    'ConflictResolver': 'umanip_ros.core.curation.resolver',
    'AleatoricUncertainty': 'umanip_ros.core.curation.uncertainty',
    'BCPolicy': 'umanip_ros.core.policy.estimators',
    'MDNPolicy': 'umanip_ros.core.policy.estimators',
    'load_policy': 'umanip_ros.core.policy.io',
    'CurationParams': 'umanip_ros.core.curation.params',
    'curate': 'umanip_ros.core.curation.pipeline',
    'Dataset': 'umanip_ros.core.data.dataset',
    'read_dataset': 'umanip_ros.core.data.bag_reader',
    'load_scenario': 'umanip_ros.core.task.scenario',
    'UmanipError': 'umanip_ros.core.errors',
    'BagFormatError': 'umanip_ros.core.errors',
    'ConfigError': 'umanip_ros.core.errors',
    'DataError': 'umanip_ros.core.errors',
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name not in _EXPORTS:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value
    return value
