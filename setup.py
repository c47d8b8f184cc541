"""ament_python package gear_bench (ROS nodes, CLI) with the gear_model library."""
import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'gear_bench'

# One entry per ROS node executable (one node per file in gear_bench/nodes/).
NODES = [
    'servo_drive', 'brake', 'gear_pair', 'encoders', 'torque_meters',
    'accelerometer', 'analyzer', 'recorder', 'dashboard', 'foxglove_bridge',
]


def _files(pattern):
    return [f for f in glob.glob(pattern, recursive=True) if os.path.isfile(f)]


data_files = [
    ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
    ('share/' + PACKAGE, ['package.xml']),
    ('share/' + PACKAGE + '/launch', _files('launch/*.py')),
    ('share/' + PACKAGE + '/config', _files('config/*.yaml') + _files('config/*.json')),
    ('share/' + PACKAGE + '/config/models', _files('config/models/*.yaml')),
    ('share/' + PACKAGE + '/config/scenarios', _files('config/scenarios/*.yaml')),
    # Wrapper scripts so that `ros2 run gear_bench <node>` finds the nodes in
    # <prefix>/lib/gear_bench/ after a plain `pip install .` as well.
    ('lib/' + PACKAGE, _files('scripts/ros2run/*')),
]

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=data_files,
    include_package_data=True,
    package_data={'gear_model': ['data/*.yaml'], 'gear_bench': ['web/*.html', 'web/*.js', 'web/*.css',
                                                                 'web/vendor/*']},
    install_requires=['setuptools', 'numpy', 'scipy', 'PyYAML', 'numba', 'rosbags', 'foxglove-sdk'],
    zip_safe=False,
    maintainer='gear_bench developers',
    maintainer_email='dev@gear-bench.invalid',
    description='Emulated steel-POM gear test bench: ROS 2 nodes, gear pair model, diagnosis.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'gear-bench = gear_bench.cli:main',
        ] + ['{0} = gear_bench.nodes.{0}:main'.format(n) for n in NODES],
    },
)
