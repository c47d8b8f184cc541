"""docs/nodes.md: its parameter tables say what the nodes declare (names, defaults, valid ranges).

The tables are written by hand; this pins them to the ``PARAMETERS`` of every
node so that a changed default or a new parameter cannot drift from the docs.
"""
import importlib
import math
import os
import re

import pytest
import yaml

from gear_bench.nodes import NODES

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: Every node has its parameter table in docs/nodes.md but the analyzer's (docs/analysis.md) and the
#: recorder's (docs/recording.md).
DOCUMENTED = tuple(n for n in NODES if n not in ('analyzer', 'recorder'))


def _tables():
    """{node: {parameter: (default cell, valid cell)}} of the `### `node`` tables of docs/nodes.md."""
    text = open(os.path.join(REPO, 'docs', 'nodes.md'), encoding='utf-8').read()
    tables = {}
    for node, body in re.findall(r'^### `(\w+)`\n\n(\|.*?)(?:\n\n|\Z)', text, flags=re.S | re.M):
        rows = [line.split('|')[1:-1] for line in body.splitlines()[2:]]
        tables[node] = {r[0].strip().strip('`'): (r[1].strip(), r[2].strip()) for r in rows}
    return tables


def _valid(spec):
    if spec.choices:
        return ' / '.join(str(c) for c in spec.choices)
    if spec.min_value is None and spec.max_value is None:
        return ''
    return '[%s, %s]' % tuple('' if v is None else '%g' % v for v in (spec.min_value, spec.max_value))


def _same_default(cell, default):
    cell = cell.strip('`')
    value = yaml.safe_load(cell.strip("'") if isinstance(default, str) else cell)
    if isinstance(default, str):
        return value == default or (default == '' and value is None)
    if isinstance(default, float):
        return isinstance(value, (int, float)) and math.isclose(value, default, rel_tol=1e-12)
    return value == default


@pytest.mark.parametrize('node', DOCUMENTED)
def test_parameter_table_matches_the_declared_parameters(node):
    specs = {s.name: s for s in importlib.import_module('gear_bench.nodes.' + node).PARAMETERS}
    table = _tables()[node]
    assert list(table) == list(specs), 'docs/nodes.md `%s`: document exactly the declared parameters' % node
    for name, spec in specs.items():
        default, valid = table[name]
        assert _same_default(default, spec.default), (node, name, default, spec.default)
        assert valid == _valid(spec), (node, name, valid, _valid(spec))
