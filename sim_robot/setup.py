"""ament_python set-up of sim_robot: the simulated range-sensing robot node."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'sim_robot'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='og_planner developers',
    maintainer_email='dev@og-planner.local',
    description='Simulated range-sensing robot for og_planner.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'sim_robot_node = sim_robot.entry:main',
        ],
    },
)
