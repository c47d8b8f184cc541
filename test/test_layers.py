"""gear_model's layers (issue 18): physics <- bench <- analysis; an import never runs up a layer.

The package docstring (gear_model/__init__.py) names every module of each layer; gear_model imports
neither gear_bench nor ROS.
"""
import ast
import os
import pathlib

import pytest

import gear_model

ROOT = pathlib.Path(gear_model.__file__).parent
#: layer of each subpackage; the effect catalogue (gear_model.effects, the user effects' surface) is physics
LAYERS = {'physics': 0, 'effects': 0, 'bench': 1, 'analysis': 2}
MODULES = sorted(p for p in ROOT.rglob('*.py') if p.name != '__init__.py' or p.parent != ROOT)


def _layer(module):
    parts = module.split('.')
    return LAYERS[parts[1]] if len(parts) > 1 and parts[1] in LAYERS else None


def _imports(path):
    tree = ast.parse(path.read_text(encoding='utf-8'))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            if node.module == 'gear_model':
                yield from ('gear_model.' + a.name for a in node.names)
            else:
                yield node.module
        elif isinstance(node, ast.Import):
            yield from (a.name for a in node.names)


@pytest.mark.parametrize('path', MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_import_runs_up_a_layer(path):
    own = _layer('gear_model.' + '.'.join(path.relative_to(ROOT).with_suffix('').parts))
    assert own is not None, '%s is in no layer: put it in physics/, bench/ or analysis/' % path
    for name in _imports(path):
        assert not name.startswith(('gear_bench', 'rclpy')), '%s imports %s' % (path, name)
        if name.startswith('gear_model.'):
            assert _layer(name) is not None and _layer(name) <= own, '%s (layer %d) imports %s' % (path, own, name)


def test_the_package_docstring_names_every_module_of_its_layer():
    doc = gear_model.__doc__
    for path in MODULES:
        if path.parent.name in ('physics', 'bench', 'analysis') and path.name != '__init__.py':
            assert '\n    %s ' % path.stem in doc, '%s is missing from gear_model/__init__.py' % path
    assert os.path.isdir(ROOT / 'effects') and 'effects/' in doc
