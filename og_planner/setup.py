"""ament_python set-up of og_planner: planning core, planner and tracker nodes, tools."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'og_planner'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={'og_planner.core.models': ['scenario_files/*.yaml',
                                            'scenario_library/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        # the scenario library (issue 18), also package data of og_planner.core.models
        ('share/' + package_name + '/scenarios',
         glob('og_planner/core/models/scenario_library/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='og_planner developers',
    maintainer_email='dev@og-planner.local',
    description='OG, SFIM and T-LQG path planning under observation uncertainty.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'og-plan = og_planner.plan_cli:main',
            'og-scenarios = og_planner.scenarios_cli:main',
            'og-demo = og_planner.demo.cli:main',
            'og-report = og_planner.report.cli:main',
            'og-report-all = og_planner.report.cli:main_all',
            'og-bench = og_planner.sweep.cli:main',
            'og-bag-repair = og_planner.bag.recovery:main',
            'recorder_node = og_planner.ros.entry:recorder_node',
            'planner_node = og_planner.ros.entry:planner_node',
            'tracker_node = og_planner.ros.entry:tracker_node',
        ],
    },
)
