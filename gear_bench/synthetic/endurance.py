"""A synthetic endurance test: a bag every few minutes of a bench whose wheel tooth cracks and whose POM softens.

The campaign's proof (docs/campaign.md, test/test_campaign.py). On a bench
drawn away from the model (:func:`gear_bench.synthetic.drawn_bench.draw_bench`), one
healthy bag to calibrate on, then ``n_bags`` bags, each ``interval_s`` of
test time after the last: wheel tooth ``TOOTH`` loses stiffness linearly
from ``loss_start`` to ``loss_end`` (a crack growing) while the POM modulus
falls linearly by ``modulus_drop`` (the flanks heating and wearing). The
truth goes to ``answer_key.json`` beside the bags, which the campaign never
reads. The bags are recorded in bench time (no start time in their
metadata): the campaign orders them as given.
"""
import json
import os

import numpy as np

from gear_bench.synthetic.drawn_bench import draw_bench, record

__all__ = ['write_endurance', 'TOOTH']

#: The wheel tooth that cracks.
TOOTH = 11


def write_endurance(out_dir, model, n_bags=6, seed=61, loss_start=0.15, loss_end=0.45, modulus_drop=0.06,
                    interval_s=600.0, operating_points=((600.0, 10.0, 2.5),)):
    """Write ``healthy/`` and ``bag_000`` ... under ``out_dir``; returns the answer key (also in answer_key.json)."""
    os.makedirs(out_dir, exist_ok=False)
    draw = draw_bench(model, seed, start='rest')
    ops = [tuple(op) for op in operating_points]
    record(os.path.join(out_dir, 'healthy'), model, draw, ops, seed=seed)
    pom = {k: draw.overrides[k] for k in ('materials.pom.modulus_at_0c_pa', 'materials.pom.modulus_slope_pa_per_k')}
    key = {'tooth': TOOTH, 'interval_s': interval_s, 'bags': []}
    for i, frac in enumerate(np.linspace(0.0, 1.0, n_bags)):
        loss = loss_start + (loss_end - loss_start) * frac
        scale = 1.0 - modulus_drop * frac
        worn = draw.__class__(**dict(vars(draw), overrides=dict(draw.overrides, **{k: v * scale for k, v in pom.items()})))
        name = 'bag_%03d' % i
        record(os.path.join(out_dir, name), model, worn, ops, seed=seed + 1 + i,
               effects={'tooth_defect': {'wheel_tooth': TOOTH, 'stiffness_loss': float(loss)}})
        key['bags'].append({'bag': name, 'test_time_s': i * interval_s, 'stiffness_loss': float(loss),
                            'pom_modulus_scale_vs_healthy': float(scale)})
    with open(os.path.join(out_dir, 'answer_key.json'), 'w', encoding='utf-8') as fh:
        json.dump(key, fh, indent=1)
    return key
