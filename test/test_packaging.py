"""The ament_python package as installed by scripts/setup.sh (`pip install .` into the venv).

These check the installed prefix (sys.prefix), not the source tree: rerun
scripts/setup.sh after changing packaging, config or launch files.
"""
import ast
import configparser
import glob
import os
import shutil
import subprocess
import sys
import types
import xml.etree.ElementTree as ET

import pytest

from processes import stop
from test_nodes import EXIT_PARAMETER_ERROR, exited_cleanly

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PREFIX = sys.prefix
SHARE = os.path.join(PREFIX, 'share', 'gear_bench')


def setup_py_version():
    """version= of the setup() call in setup.py."""
    tree = ast.parse(open(os.path.join(REPO, 'setup.py')).read())
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', None) == 'setup':
            return next(ast.literal_eval(k.value) for k in node.keywords if k.arg == 'version')
    raise KeyError('version')


from gear_bench.nodes import NODES  # noqa: E402 (setup.py reads the same list)


def test_ament_index_marker_and_package_xml_installed():
    assert os.path.isfile(os.path.join(PREFIX, 'share', 'ament_index', 'resource_index', 'packages', 'gear_bench'))
    with open(os.path.join(SHARE, 'package.xml')) as a, open(os.path.join(REPO, 'package.xml')) as b:
        assert a.read() == b.read(), 'installed package.xml is stale: run scripts/setup.sh'
    from ament_index_python.packages import get_package_share_directory
    env_prefix = os.environ.get('AMENT_PREFIX_PATH', '')
    if PREFIX in env_prefix.split(os.pathsep):
        assert os.path.realpath(get_package_share_directory('gear_bench')) == os.path.realpath(SHARE)


def test_launch_and_every_config_file_installed_unchanged():
    sources = ['launch/bench.launch.py'] + sorted(
        os.path.relpath(f, REPO) for f in glob.glob(os.path.join(REPO, 'config', '**', '*.yaml'), recursive=True))
    assert 'config/bench.yaml' in sources and 'config/scenarios/paper.yaml' in sources
    for rel in sources:
        installed = os.path.join(SHARE, rel)
        assert os.path.isfile(installed), '%s not installed (setup.py data_files)' % rel
        with open(installed) as a, open(os.path.join(REPO, rel)) as b:
            assert a.read() == b.read(), '%s is stale: run scripts/setup.sh' % installed


def test_package_xml_format3_ament_python_with_deps():
    root = ET.parse(os.path.join(REPO, 'package.xml')).getroot()
    assert root.tag == 'package' and root.get('format') == '3'
    assert root.findtext('name') == 'gear_bench'
    assert root.findtext('version') == setup_py_version()
    assert root.find('export').findtext('build_type') == 'ament_python'
    deps = {e.text for e in root if e.tag in ('depend', 'exec_depend')}
    for dep in ('rclpy', 'std_msgs', 'sensor_msgs', 'geometry_msgs', 'diagnostic_msgs', 'rosgraph_msgs',
                'launch', 'launch_ros', 'ament_index_python', 'python3-numpy', 'python3-scipy', 'python3-yaml'):
        assert dep in deps, dep
    for tag in ('description', 'maintainer', 'license'):
        assert (root.findtext(tag) or '').strip(), tag


def test_setup_cfg_puts_colcon_scripts_in_lib_package():
    cfg = configparser.ConfigParser()
    cfg.read(os.path.join(REPO, 'setup.cfg'))
    assert cfg['install']['install_scripts'] == '$base/lib/gear_bench'
    assert cfg['develop']['script_dir'] == '$base/lib/gear_bench'


def test_ros2_run_executables_for_every_node_start_and_validate_parameters():
    """Each <prefix>/lib/gear_bench/<node> runs its node: an unknown parameter exits 2 naming it.

    One node at a time (test_nodes starts eight at once with refused parameters): in the CI run of
    2026-12-24 an analyzer started here together with the nine others did not end in 90 s, and
    its stacks were not taken. A node that hangs now fails the test with every thread's stack."""
    assert set(NODES) >= {'servo_drive', 'brake', 'gear_pair', 'encoders', 'torque_meters', 'accelerometer',
                          'analyzer', 'recorder'}
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.pop('PYTHONPATH', None)   # the installed package, not the source tree
    for node in NODES:
        exe = os.path.join(PREFIX, 'lib', 'gear_bench', node)
        assert os.path.isfile(exe) and os.access(exe, os.X_OK), '%s missing or not executable' % exe
        proc = subprocess.Popen([exe, '--ros-args', '-p', 'no_such_parameter_m:=1.0'], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd='/')
        code, out, err = stop(proc, None, timeout_s=60.0)
        assert code != 'hung', '%s still running 60 s after its start; its stacks:\n%s' % (node, err[-6000:])
        assert exited_cleanly(node, code, err, EXIT_PARAMETER_ERROR), '%s: exit %s\n%s%s' % (node, code, out, err)
        assert 'no_such_parameter_m' in err, (node, err)


def test_launch_file_references_existing_executables_and_config(monkeypatch):
    """Run generate_launch_description() and its OpaqueFunction against minimal stand-ins for
    launch / launch_ros (not on PyPI); check every Node's executable and parameter files."""
    created = []

    class Action:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs
            created.append(self)

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context[self.name]

    launch = types.ModuleType('launch')
    launch.LaunchDescription = lambda actions: list(actions)
    launch.actions = types.ModuleType('launch.actions')
    launch.actions.DeclareLaunchArgument = type('DeclareLaunchArgument', (Action,), {})
    launch.actions.OpaqueFunction = type('OpaqueFunction', (Action,), {})
    launch.substitutions = types.ModuleType('launch.substitutions')
    launch.substitutions.LaunchConfiguration = LaunchConfiguration
    launch_ros = types.ModuleType('launch_ros')
    launch_ros.actions = types.ModuleType('launch_ros.actions')
    launch_ros.actions.Node = type('Node', (Action,), {})
    for name, mod in (('launch', launch), ('launch.actions', launch.actions),
                      ('launch.substitutions', launch.substitutions), ('launch_ros', launch_ros),
                      ('launch_ros.actions', launch_ros.actions)):
        monkeypatch.setitem(sys.modules, name, mod)
    monkeypatch.setenv('AMENT_PREFIX_PATH', PREFIX)
    path = os.path.join(SHARE, 'launch', 'bench.launch.py')
    ns = {'__file__': path, '__name__': 'bench_launch'}
    exec(compile(open(path).read(), path, 'exec'), ns)
    description = ns['generate_launch_description']()
    args = {a.args[0]: a.kwargs['default_value'] for a in description
            if isinstance(a, launch.actions.DeclareLaunchArgument)}
    assert {'scenario', 'setpoints', 'namespace', 'speed_up', 'record', 'bag', 'with_truth'} <= set(args)
    assert args['setpoints'] == 'program'
    (opaque,) = [a for a in description if isinstance(a, launch.actions.OpaqueFunction)]
    context = dict(args, record='true', speed_up='max')
    nodes = [a for a in opaque.kwargs['function'](context)]
    from gear_bench.launcher import SUITE, VIEWERS
    assert sorted(NODES) == sorted(SUITE + ('recorder',) + VIEWERS)       # the viewers are `up` options
    assert sorted(n.kwargs['executable'] for n in nodes) == sorted(SUITE + ('recorder',))
    for n in nodes:
        assert n.kwargs['package'] == 'gear_bench'
        assert os.access(os.path.join(PREFIX, 'lib', 'gear_bench', n.kwargs['executable']), os.X_OK)
        files = [p for p in n.kwargs['parameters'] if isinstance(p, str)]
        assert files == [os.path.join(SHARE, 'config', 'bench.yaml')]
        extra = [p for p in n.kwargs['parameters'] if isinstance(p, dict)][0]
        assert extra['use_sim_time'] is True
        if 'scenario' in extra:
            assert os.path.isfile(extra['scenario'])
    # gear_pair gates its start like `gear-bench up` (gear_bench.launcher.start_gates: one source)
    from gear_bench.launcher import SUITE, start_gates
    for record, with_truth in (('true', 'true'), ('true', 'false'), ('false', 'true')):
        nodes = opaque.kwargs['function'](dict(context, record=record, with_truth=with_truth))
        (gear_pair,) = [n for n in nodes if n.kwargs['executable'] == 'gear_pair']
        gates = [p for p in gear_pair.kwargs['parameters'] if isinstance(p, dict)][0]['start_subscribers']
        assert gates == start_gates(SUITE, recorder=record == 'true', with_truth=record == with_truth == 'true')
        assert gates[0] == 'truth/plant=%d' % (5 + (record == with_truth == 'true')), gates
    with pytest.raises(RuntimeError, match='no_such_scenario'):
        opaque.kwargs['function'](dict(context, scenario='no_such_scenario'))
    # setpoints:=external: drive and brake take their setpoint topics only (no program), the plant its scenario
    nodes = opaque.kwargs['function'](dict(context, setpoints='external'))
    scenario_of = {n.kwargs['executable']: [p for p in n.kwargs['parameters'] if isinstance(p, dict)][0].get('scenario')
                   for n in nodes}
    assert scenario_of['servo_drive'] is None and scenario_of['brake'] is None and scenario_of['gear_pair']
    with pytest.raises(RuntimeError, match='setpoints'):
        opaque.kwargs['function'](dict(context, setpoints='topic'))


def test_ros2_run_wrapper_uses_the_prefix_python_without_a_console_script(tmp_path):
    """<prefix>/lib/gear_bench/<node> without <prefix>/bin/<node>: the prefix's own python3, not the PATH's."""
    wrapper = os.path.join(REPO, 'scripts', 'ros2run', 'encoders')
    lib = tmp_path / 'lib' / 'gear_bench'
    lib.mkdir(parents=True)
    (tmp_path / 'bin').mkdir()
    shutil.copy(wrapper, lib / 'encoders')
    fake = tmp_path / 'bin' / 'python3'
    fake.write_text('#!/bin/sh\necho "prefix python: $*"\n')
    fake.chmod(0o755)
    out = subprocess.run([str(lib / 'encoders'), '--ros-args'], capture_output=True, text=True, timeout=10,
                         env=dict(os.environ, PATH='/usr/bin:/bin'))
    assert out.returncode == 0 and out.stdout.strip() == 'prefix python: -m gear_bench.nodes.encoders --ros-args'
    fake.unlink()
    out = subprocess.run([str(lib / 'encoders')], capture_output=True, text=True, timeout=10)
    assert out.returncode == 127 and 'reinstall gear_bench' in out.stderr


def test_installed_launcher_finds_config_in_share():
    env = dict(os.environ)
    env.pop('PYTHONPATH', None)
    out = subprocess.run([sys.executable, '-c', 'from gear_bench import launcher; print(launcher.config_dir()); '
                          'print(launcher.scenario_path("paper"))'],
                         env=env, cwd='/', capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == [os.path.join(SHARE, 'config'),
                                  os.path.join(SHARE, 'config', 'scenarios', 'paper.yaml')]
