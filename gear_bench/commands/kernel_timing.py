"""Child process of `gear-bench benchmark plant --against REF`: time one build's RK4 kernel.

Run as a script with another build's source tree first on the path
(``python kernel_timing.py ROOT SECONDS REPEATS``): it imports that tree's
``gear_model`` (the layout of before and after the physics/ split), builds its
``config/models/paper.yaml`` with the paper's effects and with every catalogue
effect (:data:`gear_bench.commands.benchmark.CATALOGUE_EFFECTS`, passed as JSON
on stdin so that the child needs nothing of this build), and prints JSON: the best
ns per output sample of each case over ``REPEATS`` runs of ``SECONDS`` simulated
seconds at 600 rpm, 10 N m, 50 kHz.
"""
import importlib
import json
import os
import sys
import time


def _module(*names):
    """The first of ``names`` that imports (the module moved between builds)."""
    for name in names:
        try:
            return importlib.import_module(name)
        except ImportError:
            continue
    raise ImportError('none of %s in this build' % ', '.join(names))


def main(root, seconds, repeats, effects):
    sys.path.insert(0, root)
    dynamics = _module('gear_model.physics.dynamics', 'gear_model.dynamics')
    model_module = _module('gear_model.physics.model', 'gear_model.model')
    if not os.path.abspath(dynamics.__file__).startswith(os.path.abspath(root)):
        raise ImportError('gear_model came from %s, not from %s' % (dynamics.__file__, root))
    paper = model_module.GearPairModel.from_yaml(os.path.join(root, 'config', 'models', 'paper.yaml'))
    every = paper
    for name, parameters in effects:
        every = every.with_effect(name, **parameters)
    out = {'gear_model': os.path.dirname(os.path.abspath(importlib.import_module('gear_model').__file__))}
    for label, model in (('paper', paper), ('all_effects', every)):
        dynamics.simulate(model, 0.01, 600.0, 10.0, 50_000)        # compile or load the kernel, build the spec
        best = float('inf')
        for _ in range(repeats):
            start = time.perf_counter()
            dynamics.simulate(model, seconds, 600.0, 10.0, 50_000)
            best = min(best, time.perf_counter() - start)
        out[label + '_ns_per_sample'] = best / (seconds * 50_000) * 1e9
    return out


if __name__ == '__main__':
    print(json.dumps(main(sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), json.load(sys.stdin))))
