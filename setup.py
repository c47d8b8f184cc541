"""ament_python package gear_bench (ROS nodes, CLI) with the gear_model library."""
import ast
import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'gear_bench'


def _nodes():
    """gear_bench.nodes.NODES (read, not imported: the build needs no ROS): one executable per node."""
    here = os.path.dirname(os.path.abspath(__file__))
    with open(os.path.join(here, PACKAGE, 'nodes', '__init__.py'), encoding='utf-8') as fh:
        tree = ast.parse(fh.read())
    return next(ast.literal_eval(n.value) for n in tree.body
                if isinstance(n, ast.Assign) and n.targets[0].id == 'NODES')


NODES = _nodes()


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
    package_data={'gear_bench.dashboard': ['web/*.html', 'web/*.js', 'web/*.css', 'web/vendor/*']},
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
