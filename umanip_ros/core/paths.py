"""Where the package's data files live: ``config/`` and ``urdf/``.

In a source checkout (``pip install -e .``) they sit beside the ``umanip_ros`` package; after
``colcon build`` they are installed into ``<prefix>/share/umanip_ros``.  ``UMANIP_SHARE_DIR``
overrides both.
"""

import os
from pathlib import Path

from umanip_ros.core.errors import ConfigError

PACKAGE = 'umanip_ros'


def share_dir():
    """The folder holding ``config/`` and ``urdf/``."""
    override = os.environ.get('UMANIP_SHARE_DIR')
    if override:
        return Path(override)
    here = Path(__file__).resolve()
    checkout = here.parents[2]
    if (checkout / 'package.xml').is_file() and (checkout / 'config').is_dir():
        return checkout
    for parent in here.parents:
        candidate = parent / 'share' / PACKAGE
        if (candidate / 'config').is_dir():
            return candidate
    raise ConfigError(f'cannot find the {PACKAGE} share folder (config/, urdf/) from {here}; '
                      'set UMANIP_SHARE_DIR')


def config_dir():
    return share_dir() / 'config'


def scenario_dir():
    return config_dir() / 'scenarios'


def urdf_dir():
    return share_dir() / 'urdf'
