"""`gear-bench orders` on run-ups of the bench (gear_bench.bags.synthesis, drawn benches).

A run-up 100 -> 800 rpm in 20 s at 5 N m (config/scenarios/run_up.yaml's program) recorded on
the paper plant and on a drawn bench whose POM is softer than the model's (modulus x0.75, with
the drawn bench's other values and forms). The measured mesh mode comes from the DTE's mesh
harmonics; the model's from the model replayed on the same inputs; the drawn bench's true
mode only from its plant spec, to judge the ratio.
"""
import dataclasses
import json
import math
import os
import subprocess
import sys

import pytest

from gear_bench.bags.synthesis import synthesize_bag
from gear_bench.synthetic.drawn_bench import draw_bench, record
from gear_model.analysis.compare import default_model_path
from gear_model.physics.model import GearPairModel

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RUN_UP = [(100.0, 5.0, 2.0), (100.0, 5.0, 20.0, 800.0), (800.0, 5.0, 1.0)]


def _orders(bag, out, *extra):
    run = subprocess.run([sys.executable, '-m', 'gear_bench.cli', 'orders', str(bag), '--out', str(out), '--json',
                          *extra], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


def _mesh_mode_hz(model):
    spec = model.build_spec(5.0, 450.0)
    return math.sqrt(spec.mean_stiffness_n_m / spec.equivalent_mass_kg) / (2 * math.pi)


def test_run_up_of_the_paper_plant_shows_the_models_mesh_mode_and_crossings(tmp_path):
    model = GearPairModel.from_yaml(default_model_path())
    synthesize_bag(tmp_path / 'bag', model, RUN_UP, seed=3)
    doc = _orders(tmp_path / 'bag', tmp_path / 'out')
    measured, predicted = doc['measured_mode'], doc['model_mode']
    assert abs(doc['mode_error_pct']) < 5.0, doc
    for k, rpm in measured['crossing_speed_rpm'].items():      # the crossings within the sweep
        if k in predicted['crossing_speed_rpm']:
            assert abs(predicted['crossing_speed_rpm'][k] / rpm - 1) < 0.05, (k, rpm, predicted)
    assert {'5', '6', '7', '8'} <= set(measured['crossing_speed_rpm'])
    assert doc['speed_span_rpm'][0] < 110 and doc['speed_span_rpm'][1] > 780
    for name in ('orders_dte.csv', 'campbell_dte.png', 'waterfall_dte.png'):
        assert (tmp_path / 'out' / name).stat().st_size > 1000, name
    header = (tmp_path / 'out' / 'orders_dte.csv').read_text().splitlines()[0].split(',')
    assert header[:3] == ['time_s', 'pinion_speed_rpm', 'order_0_m'] and 'order_21_m' in header


def test_a_softer_bench_shows_its_own_mode_and_how_far_the_model_is_off(tmp_path):
    model = GearPairModel.from_yaml(default_model_path())
    draw = draw_bench(model, 23)
    softer = dict(draw.overrides)
    for key in ('materials.pom.modulus_at_0c_pa', 'materials.pom.modulus_slope_pa_per_k'):
        softer[key] *= 0.75
    draw = dataclasses.replace(draw, overrides=softer)
    record(tmp_path / 'bag', model, draw, RUN_UP, seed=23, start='rest')
    truth = _mesh_mode_hz(draw.plant(model, {})) / _mesh_mode_hz(model)
    doc = _orders(tmp_path / 'bag', tmp_path / 'out')
    seen = doc['measured_mode']['natural_frequency_hz'] / doc['model_mode']['natural_frequency_hz']
    assert truth < 0.92                                            # a mode the model misses by > 8 %
    assert seen == pytest.approx(truth, rel=0.03), (seen, truth, doc)
