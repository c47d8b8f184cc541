"""Session-wide test environment: an isolated ROS 2 domain on localhost.

Every test process and the nodes it starts inherit these variables, so
parallel test runs on one machine never see each other's topics.
"""
import os
import random
import sys

os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(100, 200)))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)

import pytest  # noqa: E402

#: The test tiers (markers declared in setup.cfg): every module of a tier, in one place. The quick tier
#: (`scripts/test.sh --quick`) is everything else plus gear_model's doctests (a test may carry a tier's
#: marker of its own, e.g. four of the five effect templates of test_user_effects.py are `slow`).
TIERS = {
    'ros': ('test_nodes.py', 'test_launcher.py', 'test_faults.py', 'test_recorder.py', 'test_analyzer_node.py',
            'test_lockstep_metrics.py', 'test_effect_loop.py', 'test_packaging.py', 'test_dashboard.py'),
    'browser': ('test_dashboard.py',),
    'dask': ('test_campaign.py',),
    'slow': ('test_diagnosis.py', 'test_devbench.py', 'test_effect_loop.py', 'test_campaign.py', 'test_paper_check.py',
             'test_bag_damage.py', 'test_sweeps.py'),
}


@pytest.fixture(scope='module')
def pair():
    """The paper pair from config/gear_pair.yaml: ``(parameters, GearGeometry)``."""
    from gear_model.physics.geometry import GearGeometry
    from gear_model.physics.parameters import load_parameters
    parameters = load_parameters()
    return parameters, GearGeometry.from_parameters(parameters)


def pytest_collection_modifyitems(config, items):
    """Mark each test with the tiers of its module (TIERS)."""
    for item in items:
        name = item.path.name
        for marker, modules in TIERS.items():
            if name in modules:
                item.add_marker(getattr(pytest.mark, marker))
