"""Calibrate -> diagnose study on drawn benches (the table in docs/diagnosis.md).

Usage: ``python scripts/diagnosis_study.py OUT_DIR SEEDS [--rpm RPM] [--loads LOW,HIGH] [--brake-fluctuation SD]`` (SEEDS:
comma-separated, e.g. ``11,12,13,14,15,16``), after ``source scripts/env.sh``.

For each seed a bench is drawn away from config/models/paper.yaml
(:func:`gear_bench.synthetic.drawn_bench.draw_bench`), its values and its *forms*
(:data:`gear_bench.synthetic.drawn_bench.FORMS`: what the accelerometer responds to, the
DAQ's sampling, whether a runout moves the contact, where a crack acts, where
the drive loop closes); an odd seed runs one load (10 N m, 8 s), an even one two
(5 then 10 N m, 4 s each), at 600 rpm or at the speed given with ``--rpm``; with
``--loads LOW,HIGH`` [N m] an odd seed runs LOW alone and an even one LOW then HIGH;
``--brake-fluctuation SD`` sets the brake torque's relative sd instead of the drawn one. The
paper model is calibrated on a healthy run, then diagnosed on seven runs:
healthy, and each catalogue effect hidden at a drawn realistic magnitude,
recordings starting at rest or rolling in turn. It prints one line per case and
a summary: verdicts right per case and per form, |fitted/true - 1| (phases in
rad, in the encoders' frame) and |fitted - true| / reported sd.
The bags are written into OUT_DIR, which must not exist yet.
"""
import math
import os
import sys
import time

import numpy as np

from gear_bench.bags.reader import load_measurement
from gear_bench.synthetic.drawn_bench import FORMS, REALISTIC_EFFECTS, draw_bench, in_encoder_frame, record
from gear_model.analysis.calibration import calibrate
from gear_model.bench.chain import MeasurementChain
from gear_model.analysis.compare import default_model_path
from gear_model.analysis.diagnosis import diagnose
from gear_model.physics.model import GearPairModel
from gear_model.physics.parameters import ParameterError


def parameter_errors(truth, fitted, sd):
    """({name: error}, {name: |error| / reported sd}): relative for magnitudes, wrapped absolute [rad]
    for phases, 0/1 for the tooth; the z-score of each smooth parameter with a reported sd."""
    errors, z = {}, {}
    for key, value in truth.items():
        pairs = ([('%s[%d]' % (key, i), v) for i, v in enumerate(value)] if isinstance(value, (tuple, list))
                 else [(key, value)])
        for name, true in pairs:
            got = fitted[name]
            if 'phase' in key:
                diff = (got - true + math.pi) % (2 * math.pi) - math.pi
                errors[name] = abs(diff)
            elif isinstance(true, int):
                errors[name] = float(got != true)
                continue
            else:
                diff = got - true
                errors[name] = abs(got / true - 1.0)
            if sd.get(name):
                z[name] = abs(diff) / sd[name]
    return errors, z


def run_bench(base, seed, out, rpm=600.0, loads=None, brake_fluctuation=None):
    """Calibrate and diagnose one drawn bench (``loads``: (low, high) [N m], module docstring); return
    a list of case records."""
    draw = draw_bench(base, seed)
    if brake_fluctuation is not None:
        draw.sensor_parameters['brake']['torque_fluctuation'] = brake_fluctuation
    low, high = loads or (5.0, 10.0)
    single = low if loads else 10.0
    ops = [(rpm, low, 4.0), (rpm, high, 4.0)] if seed % 2 == 0 else [(rpm, single, 8.0)]
    bag = '%s/b%d_calibration' % (out, seed)
    record(bag, base, draw, ops, seed=seed * 100)
    started = time.perf_counter()
    calibration = calibrate(load_measurement(bag), base, MeasurementChain.from_mapping({}))
    model = calibration.calibrated_model()
    chain = MeasurementChain.from_mapping(model.sensors)
    print('bench %d (%s load(s), calibration start %s, forms %s): calibrated in %.1f s, healthy after: %s'
          % (seed, len(ops), draw.start, draw.forms, time.perf_counter() - started, calibration.healthy), flush=True)
    pinion_teeth, wheel_teeth = base.params.pinion.teeth, base.params.wheel.teeth
    cases = []
    for index, name in enumerate(['healthy'] + list(REALISTIC_EFFECTS)):
        rng = np.random.default_rng(seed * 1000 + index)
        truth = {} if name == 'healthy' else {name: REALISTIC_EFFECTS[name](rng)}
        start = 'rolling' if (seed + index) % 2 else 'rest'
        bag = '%s/b%d_%s' % (out, seed, name)
        angle = record(bag, base, draw, ops, effects=truth, seed=seed * 100 + index + 1, start=start)
        started = time.perf_counter()
        try:
            result = diagnose(load_measurement(bag), model, chain)
        except ParameterError as e:
            # a bag no diagnosis can take (e.g. a drive train in resonance: no steady condition) is a
            # wrong case, with the reason the user is given
            print('  %-24s %-7s %5.1f s WRONG %s' % (name, start, time.perf_counter() - started, e), flush=True)
            cases.append(dict(name=name, right=False, seconds=time.perf_counter() - started, errors={}, z={},
                              forms=dict(draw.forms)))
            continue
        seconds = time.perf_counter() - started
        right = (result.verdict['kind'] == 'no_missing_effect' if name == 'healthy'
                 else result.verdict.get('effect') == name)
        errors, z = {}, {}
        if name != 'healthy':
            candidate = next(c for c in result.candidates if c.name == name)
            errors, z = parameter_errors(in_encoder_frame(name, truth[name], angle - result.mesh_phase_rad,
                                                          pinion_teeth, wheel_teeth),
                                         candidate.parameters, candidate.uncertainty)
        print('  %-24s %-7s %5.1f s %-5s %-18s %s' % (name, start, seconds, 'right' if right else 'WRONG',
                                                       result.verdict['kind'], result.verdict.get('effect') or ''),
              flush=True)
        if errors:
            print('      ' + ', '.join('%s %.3g' % item for item in errors.items()), flush=True)
            print('      z: ' + ', '.join('%s %.2g' % item for item in z.items()), flush=True)
        if not right or result.verdict.get('remainder'):
            print('      ' + result.verdict['text'][:400], flush=True)
        cases.append(dict(name=name, right=right, seconds=seconds, errors=errors, z=z, forms=dict(draw.forms)))
    return cases


def summarize(cases):
    """Print verdicts right and the worst / median parameter error per effect, then right per form."""
    print('\n%-24s %-8s %s' % ('case', 'right', 'parameter error: max (median); |error| / sd: max'))
    for name in ['healthy'] + list(REALISTIC_EFFECTS):
        mine = [c for c in cases if c['name'] == name]
        keys = sorted({k.split('[')[0] for c in mine for k in c['errors']})
        words = []
        for key in keys:
            values = [v for c in mine for k, v in c['errors'].items() if k.split('[')[0] == key]
            zs = [v for c in mine for k, v in c['z'].items() if k.split('[')[0] == key]
            words.append('%s %.3g (%.3g)%s' % (key, max(values), float(np.median(values)),
                                               '; z %.2g' % max(zs) if zs else ''))
        print('%-24s %d/%-6d %s' % (name, sum(c['right'] for c in mine), len(mine), ', '.join(words)))
    print('\nright per form (cases of the benches that had it):')
    for form in FORMS:
        print('  %-24s %s' % (form, ', '.join('%s %d/%d' % (choice, sum(c['right'] for c in cases if c['forms'][form] == choice),
                                                          sum(1 for c in cases if c['forms'][form] == choice))
                                            for choice in FORMS[form])))
    print('RIGHT %d of %d; diagnosis %.0f-%.0f s' % (sum(c['right'] for c in cases), len(cases),
                                                    min(c['seconds'] for c in cases),
                                                    max(c['seconds'] for c in cases)))


def _option(argv, name, parse, default=None):
    """(value of ``name VALUE`` in ``argv`` parsed, else ``default``; argv without the pair)."""
    if name not in argv:
        return default, argv
    i = argv.index(name)
    return parse(argv[i + 1]), argv[:i] + argv[i + 2:]


def main(argv):
    rpm, argv = _option(argv, '--rpm', float, 600.0)
    loads, argv = _option(argv, '--loads', lambda v: tuple(float(x) for x in v.split(',')))
    if loads is not None and len(loads) != 2:
        sys.exit('--loads LOW,HIGH: two loads [N m], e.g. 2,20 (got %s)' % ','.join('%g' % v for v in loads))
    brake_fluctuation, argv = _option(argv, '--brake-fluctuation', float)
    if len(argv) != 3:
        sys.exit(__doc__)
    if os.path.exists(argv[1]):
        sys.exit('OUT_DIR %s exists: give a new directory for the study\'s bags' % argv[1])
    os.makedirs(argv[1])
    base = GearPairModel.from_yaml(default_model_path())
    cases = []
    for seed in (int(s) for s in argv[2].split(',')):
        cases += run_bench(base, seed, argv[1], rpm, loads, brake_fluctuation)
    summarize(cases)


if __name__ == '__main__':
    main(sys.argv)
