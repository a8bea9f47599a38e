"""Build script for the hand_retarget_ros ament_python package.

One ROS package holds three Python packages under ``src/`` (docs/contracts.md §1). ``colcon build``
and ``pip install -e .`` both use this file; ``setup.cfg`` puts the console scripts under
``lib/hand_retarget_ros`` so that ``ros2 run hand_retarget_ros <exe>`` finds them.
"""

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'hand_retarget_ros'
SHARE = os.path.join('share', PACKAGE)


def tree(src: str, dst: str) -> list[tuple[str, list[str]]]:
    """data_files entries installing every file under ``src`` into ``dst``, keeping subfolders."""
    entries = []
    for dirpath, dirnames, filenames in os.walk(src):
        dirnames[:] = sorted(d for d in dirnames if d != '__pycache__')
        files = sorted(os.path.join(dirpath, f) for f in filenames)
        if files:
            rel = os.path.relpath(dirpath, src)
            entries.append((os.path.normpath(os.path.join(dst, rel)), files))
    return entries


data_files = [
    ('share/ament_index/resource_index/packages', [os.path.join('resource', PACKAGE)]),
    (SHARE, ['package.xml']),
    *tree('config', os.path.join(SHARE, 'config')),
    *tree('urdf', os.path.join(SHARE, 'urdf')),
    # the shipped grasp policy and its training record (gail_policy.checkpoint.SHIPPED_CHECKPOINT finds them here)
    (os.path.join(SHARE, 'models'), ['models/grasp_policy.pt', 'models/grasp_policy.json']),
]
launch_files = sorted(glob(os.path.join('launch', '*.py')))
if launch_files:
    data_files.append((os.path.join(SHARE, 'launch'), launch_files))

setup(
    name=PACKAGE,
    version='0.1.0',
    description='Task-oriented hand motion retargeting (IK + Hybrid PSO) for ROS 2 Jazzy and MuJoCo',
    license='Apache-2.0',
    maintainer='hand_retarget_ros maintainers',
    maintainer_email='maintainer@example.com',
    python_requires='>=3.10',
    package_dir={'': 'src'},
    packages=find_packages('src'),
    package_data={PACKAGE: ['models/*.xml'], 'hand_pose_estimator': ['models/*.pt', 'models/*.json']},
    data_files=data_files,
    install_requires=['setuptools'],
    zip_safe=False,
    entry_points={
        'console_scripts': [
            'hand-retarget = hand_retarget_ros.cli:main',
            'recorder_node = hand_retarget_ros.ros.nodes.recorder_node:main',
            'sim_node = hand_retarget_ros.ros.nodes.sim_node:main',
            'retarget_node = hand_retarget_ros.ros.nodes.retarget_node:main',
            'skeleton_player = hand_retarget_ros.ros.nodes.skeleton_player:main',
            'foxglove_node = hand_retarget_ros.ros.nodes.foxglove_node:main',
            'camera_node = hand_pose_estimator.nodes.camera_node:main',
            'hpe_node = hand_pose_estimator.nodes.hpe_node:main',
            'policy_node = gail_policy.nodes.policy_node:main',
        ],
    },
)
