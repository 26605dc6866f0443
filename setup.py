"""Install umanip_ros as an ament_python package (``colcon build``) or with ``pip install -e .``.

The executables are listed once, in ``CONSOLE_SCRIPTS``: ``colcon build`` installs each one into
``lib/umanip_ros/`` (where ``ros2 run umanip_ros <name>`` looks), ``pip install -e .`` into the
virtualenv's ``bin/``, and ``test/test_package.py`` reads the same list to check the install.
Data files (``config/`` with its subfolders, ``launch/``, ``urdf/``) go to ``share/umanip_ros/``,
where ``umanip_ros.core.paths`` finds them after an install.
"""

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'umanip_ros'

# One line per executable: '<name> = <module>:<function>'.  Add new ones here only.
CONSOLE_SCRIPTS = [
    'umanip = umanip_ros.cli:run',
    'iiwa_sim = umanip_ros.nodes.iiwa_sim:main',
    'ee_pose = umanip_ros.nodes.ee_pose:main',
    'scripted_teacher = umanip_ros.nodes.scripted_teacher:main',
    'teleop_relay = umanip_ros.nodes.teleop_relay:main',
    'curator = umanip_ros.nodes.curator:main',
    'policy = umanip_ros.nodes.policy:main',
    'coach = umanip_ros.nodes.coach:main',
    'replay = umanip_ros.nodes.replay:main',
]


def tree(folder):
    """``data_files`` entries installing every file under ``folder``, keeping subfolders."""
    entries = []
    for root, dirs, files in os.walk(folder):
        # Sorted so the install is the same on every machine; caches are not data.
        dirs[:] = sorted(d for d in dirs if d != '__pycache__')
        paths = sorted(os.path.join(root, name) for name in files)
        if paths:
            entries.append((os.path.join('share', PACKAGE, root), paths))
    return entries


def flat(folder):
    """``data_files`` entry for the files directly inside ``folder`` (none if it is missing)."""
    paths = sorted(p for p in glob(os.path.join(folder, '*')) if os.path.isfile(p))
    return [(os.path.join('share', PACKAGE, folder), paths)] if paths else []


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        *tree('config'),
        *flat('launch'),
        *flat('urdf'),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='umanip_ros maintainers',
    maintainer_email='umanip-ros@example.com',
    description='Curating inconsistent teleoperation demonstrations of a KUKA LBR iiwa 7 '
                '(aleatoric uncertainty, DBSCAN, KDE) and learning a policy from them.',
    license='Apache-2.0',
    entry_points={'console_scripts': CONSOLE_SCRIPTS},
)
