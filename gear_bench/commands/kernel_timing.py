"""Child process of `gear-bench benchmark plant --against REF`: time builds' RK4 kernels side by side.

Run as a script (``python kernel_timing.py SECONDS ROOT [ROOT ...]``): it imports each
tree's ``gear_model`` in turn (the layout of before and after the physics/ split;
the modules of one tree are dropped from ``sys.modules`` before the next is
imported, the plants built from them are kept), builds its
``config/models/paper.yaml`` with the paper's effects and with every catalogue
effect (:data:`gear_bench.commands.benchmark.CATALOGUE_EFFECTS`, passed as JSON
on stdin so that the child needs nothing of this build), and then advances the
plants of all trees in turn, CHUNK_SAMPLES output samples each (600 rpm, 10 N m,
50 kHz, steady rolling), the order reversed every chunk, until each has run
``SECONDS`` simulated seconds per case. Chunks of the trees a few milliseconds
apart see the same machine: their ratio is immune to the machine's speed changing
from second to second, which the best of whole runs in separate processes is not.
Prints JSON: per tree and case the wall time of every chunk (the caller takes
medians and ratios over the chunks of all its child processes).
"""
import importlib
import json
import math
import os
import sys
import time

#: Output samples per timed chunk (20 ms of bench time; 0.1-0.5 ms of wall time on this machine kind).
CHUNK_SAMPLES = 1000
#: Operating point: pinion speed [rpm], input torque [N m], output sample rate [Hz].
PINION_SPEED_RPM, TORQUE_NM, SAMPLE_RATE_HZ = 600.0, 10.0, 50_000
#: The pinion speed as the speed loop's reference [rad/s].
SPEED_RAD_S = PINION_SPEED_RPM * math.pi / 30.0


def _module(*names):
    """The first of ``names`` that imports (the module moved between builds)."""
    for name in names:
        try:
            return importlib.import_module(name)
        except ImportError:
            continue
    raise ImportError('none of %s in this build' % ', '.join(names))


def _plants(root, effects):
    """{'paper': stepper, 'all_effects': stepper} of the tree in ``root``, warm (kernel loaded, 2000 samples run)."""
    for name in [n for n in sys.modules if n == 'gear_model' or n.startswith('gear_model.')]:
        del sys.modules[name]
    sys.path.insert(0, root)
    try:
        dynamics = _module('gear_model.physics.dynamics', 'gear_model.dynamics')
        model_module = _module('gear_model.physics.model', 'gear_model.model')
        if not os.path.abspath(dynamics.__file__).startswith(os.path.abspath(root)):
            raise ImportError('gear_model came from %s, not from %s' % (dynamics.__file__, root))
        paper = model_module.GearPairModel.from_yaml(os.path.join(root, 'config', 'models', 'paper.yaml'))
        package = os.path.dirname(os.path.abspath(sys.modules['gear_model'].__file__))
    finally:
        sys.path.remove(root)
    every = paper
    for name, parameters in effects:
        every = every.with_effect(name, **parameters)
    return package, {'paper': warm_plant(dynamics, paper), 'all_effects': warm_plant(dynamics, every)}


def _advance(plant, n):
    """Wall time [s] of ``n`` samples of steady rolling."""
    load = TORQUE_NM * plant.spec.geometry.z2 / plant.spec.geometry.z1
    start = time.perf_counter()
    plant.advance(n, TORQUE_NM, load, SPEED_RAD_S)
    return time.perf_counter() - start


def chunk_count(seconds):
    """Chunks of CHUNK_SAMPLES in ``seconds`` simulated seconds (at least one)."""
    return max(1, int(round(seconds * SAMPLE_RATE_HZ / CHUNK_SAMPLES)))


def interleaved_walls(plants, seconds):
    """Wall times [s] of each plant's chunks, ``seconds`` simulated seconds each: the plants (PlantSteppers,
    warm) advance CHUNK_SAMPLES in turn, the order reversed every chunk; chunk c of one plant ran next to
    chunk c of the others."""
    walls = [[] for _ in plants]
    for c in range(chunk_count(seconds)):
        for i in (range(len(plants)) if c % 2 == 0 else reversed(range(len(plants)))):
            walls[i].append(_advance(plants[i], CHUNK_SAMPLES))
    return walls


def warm_plant(dynamics, model):
    """A PlantStepper of ``model`` at the operating point, its kernel loaded and 2000 samples run."""
    plant = dynamics.PlantStepper(model, SAMPLE_RATE_HZ, TORQUE_NM, PINION_SPEED_RPM)
    _advance(plant, 2 * CHUNK_SAMPLES)
    return plant


def main(seconds, roots, effects):
    """Chunk times of every tree's plants, interleaved (module docstring)."""
    built = [_plants(root, effects) for root in roots]
    out = {'chunk_samples': CHUNK_SAMPLES, 'chunks': chunk_count(seconds), 'trees': []}
    walls = {label: interleaved_walls([plants[label] for _, plants in built], seconds)
             for label in ('paper', 'all_effects')}
    for i, root in enumerate(roots):
        tree = {'root': root, 'gear_model': built[i][0]}
        for label in ('paper', 'all_effects'):
            tree[label + '_chunk_wall_s'] = walls[label][i]
        out['trees'].append(tree)
    return out


if __name__ == '__main__':
    print(json.dumps(main(float(sys.argv[1]), sys.argv[2:], json.load(sys.stdin))))
