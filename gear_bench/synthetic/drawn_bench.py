"""Another bench of the same design: bench values and sensor chain drawn away from the model's.

A diagnosis proven only on bags made by the model that analyses them proves
nothing (an inverse crime). :func:`draw_bench` draws a bench whose ASSUMED
values and sensor chain lie anywhere in the ranges a real bench of this
design may have (docs/diagnosis.md, "Other benches"); :func:`record` runs it
offline (:func:`gear_bench.bags.synthesis.synthesize_bag`) with a hidden effect
and writes a bag. The diagnosis under test never sees the draw: it gets the
bag, as from a real bench.

Ranges (relative to the nominal values of config/gear_pair.yaml and
config/bench.yaml):

* shaft radii (gear-body term, Eq. 18) x0.7-1.3, inertias x0.7-1.3,
  design backlash x0.5-2;
* damping ratio x0.8-1.25, POM modulus x0.9-1.1 (the paper's values, measured
  elsewhere);
* accelerometer path gain x0.1-10 (its transmissibility is known to an
  order of magnitude at best), mount mode 1.5-10 kHz, damping 0.02-0.1;
* torque meters: offset +-0.2 N m, span +-2 %, bandwidth 0.5-2 kHz;
* the drive's speed loop 10-40 Hz; the brake's current and powder lags
  0.05-0.3 s and 0.03-0.3 s, its torque's fluctuation 0.01-0.1 % sd
  (:class:`gear_model.bench.actuators.TorqueFluctuation`: no real brake is
  perfectly steady, and an exactly steady one makes the motion exactly
  periodic, which no real recording is);
* the recording starts from rest (the bench's own recorder) or in steady
  rolling with the encoders zeroed under load at a random shaft angle and no
  drive/brake blocks (a DAQ-only recorder started on a running bench).

And the bench's *forms*, where the physics leaves the choice open
(:data:`FORMS`, each drawn uniformly): what the accelerometer responds to,
whether the DAQ samples it through a two-sample mean or at the instant (no
anti-alias filter), whether a runout moves the contact along the profile,
over which part of the engagement a cracked tooth loses stiffness, and where
the drive's speed loop closes on a compliant input shaft. A diagnosis proven
on values alone, with every effect and sensor in the model's exact form, is
still an inverse crime.
"""
import math
from dataclasses import dataclass, field

import numpy as np

from gear_bench.bags.synthesis import synthesize_bag

__all__ = ['BenchDraw', 'REALISTIC_EFFECTS', 'FORMS', 'EFFECT_FORMS', 'draw_bench', 'in_encoder_frame', 'record']


@dataclass(frozen=True)
class BenchDraw:
    """One drawn bench: plant overrides, sensor parameters and how its recordings start."""

    overrides: dict
    sensor_parameters: dict
    speed_loop_bandwidth_hz: float
    start: str
    seed: int
    notes: dict = field(default_factory=dict)
    forms: dict = field(default_factory=dict)

    def plant(self, model, effects=None):
        """The bench's physical pair: ``model`` with the drawn values and ``effects`` hidden in it, each
        effect in the bench's drawn form (:data:`EFFECT_FORMS`) unless ``effects`` names one."""
        plant = model.with_overrides(self.overrides)
        for name, params in (effects or {}).items():
            forms = {param: self.forms[form] for param, form in EFFECT_FORMS.get(name, {}).items()
                     if form in self.forms}
            plant = plant.with_effect(name, **dict(forms, **params))
        return plant


#: Realistic magnitudes of each catalogue effect, drawn with a numpy Generator
#: (docs/diagnosis.md): hobbed steel pinion runout 8-30 um, moulded POM wheel
#: 10-40 um; a cracked or voided POM tooth loses 20-50 % of its stiffness; dry
#: steel-POM friction 0.15-0.35; moulded-POM profile deviations 3-8 / 1.5-4 /
#: 1-2.5 um at fm / 2fm / 3fm; a coupling + torque-meter shaft of 1-5 kN m/rad
#: against a servo + reducer inertia of 2-5e-3 kg m^2.
REALISTIC_EFFECTS = {
    'pinion_runout': lambda rng: dict(eccentricity_m=rng.uniform(8e-6, 3e-5), phase_rad=rng.uniform(-np.pi, np.pi)),
    'wheel_runout': lambda rng: dict(eccentricity_m=rng.uniform(1e-5, 4e-5), phase_rad=rng.uniform(-np.pi, np.pi)),
    'tooth_defect': lambda rng: dict(wheel_tooth=int(rng.integers(0, 37)), stiffness_loss=rng.uniform(0.2, 0.5)),
    'sliding_friction': lambda rng: dict(friction_coefficient=rng.uniform(0.15, 0.35)),
    'profile_error': lambda rng: dict(
        amplitudes_m=(rng.uniform(3e-6, 8e-6), rng.uniform(1.5e-6, 4e-6), rng.uniform(1e-6, 2.5e-6)),
        phases_rad=tuple(float(x) for x in rng.uniform(-np.pi, np.pi, 3))),
    'input_shaft_compliance': lambda rng: dict(motor_inertia_kg_m2=rng.uniform(2e-3, 5e-3),
                                               shaft_stiffness_n_m_per_rad=rng.uniform(1e3, 5e3),
                                               damping_ratio=rng.uniform(0.03, 0.1)),
}


#: The forms a drawn bench takes (docs/diagnosis.md, "Forms"): name -> the choices, drawn uniformly.
FORMS = {
    'accelerometer_response': ('relative_acceleration', 'mesh_deflection'),
    'accelerometer_sampling': ('two_sample_mean', 'point'),
    'runout_contact_shift': (1, 0),
    'crack_loss_zone': (0, 1, 2),
    'drive_loop': ('motor', 'pinion'),
}
#: effect -> {its form parameter: the bench form that sets it}.
EFFECT_FORMS = {'pinion_runout': {'contact_shift': 'runout_contact_shift'},
                'wheel_runout': {'contact_shift': 'runout_contact_shift'},
                'tooth_defect': {'loss_zone': 'crack_loss_zone'}}


def in_encoder_frame(effect, parameters, shift_rad, pinion_teeth, wheel_teeth):
    """An effect's plant-frame parameters as a diagnosis of the bag sees them.

    The encoders are zeroed where the pinion stood at the first sample; the
    diagnosis fits a mesh phase, so it knows that angle only modulo one
    pinion pitch. ``shift_rad`` = zero angle - fitted mesh phase, a whole
    number of pitches.

    Returns
    -------
    dict
        ``parameters`` with phases and the tooth index moved into the encoders' frame.
    """
    out = dict(parameters)
    if effect == 'pinion_runout':
        out['phase_rad'] = parameters['phase_rad'] + shift_rad
    elif effect == 'wheel_runout':
        out['phase_rad'] = parameters['phase_rad'] + shift_rad * pinion_teeth / wheel_teeth
    elif effect == 'tooth_defect':
        pitches = int(round(shift_rad * pinion_teeth / (2.0 * math.pi)))
        out['wheel_tooth'] = (parameters['wheel_tooth'] - pitches) % wheel_teeth
    elif effect == 'profile_error':
        out['phases_rad'] = tuple(p + (k + 1) * pinion_teeth * shift_rad
                                  for k, p in enumerate(parameters['phases_rad']))
    return out


def _log_uniform(rng, low, high):
    return float(math.exp(rng.uniform(math.log(low), math.log(high))))


def draw_bench(model, seed, start=None, forms=None):
    """Draw a bench around ``model``'s nominal values (ranges in the module docstring).

    Parameters
    ----------
    model : GearPairModel
        The nominal model (its gear-pair values are the centre of the draw).
    seed : int
    start : {'rest', 'rolling'}, optional
        How its recordings start (default: drawn).
    forms : dict, optional
        Forms to set instead of drawing them (:data:`FORMS` names); ``{}`` draws all.

    Returns
    -------
    BenchDraw
    """
    rng = np.random.default_rng(seed)
    p = model.params
    pom = p.to_dict()['materials']['pom']
    modulus = rng.uniform(0.9, 1.1)
    overrides = {
        'gear_pair.pinion.shaft_radius_m': p.pinion.shaft_radius_m * rng.uniform(0.7, 1.3),
        'gear_pair.wheel.shaft_radius_m': p.wheel.shaft_radius_m * rng.uniform(0.7, 1.3),
        'gear_pair.pinion.moment_of_inertia_kg_m2': p.pinion.moment_of_inertia_kg_m2 * rng.uniform(0.7, 1.3),
        'gear_pair.wheel.moment_of_inertia_kg_m2': p.wheel.moment_of_inertia_kg_m2 * rng.uniform(0.7, 1.3),
        'gear_pair.design_backlash_m': p.design_backlash_m * _log_uniform(rng, 0.5, 2.0),
        'gear_pair.damping_ratio': p.damping_ratio * _log_uniform(rng, 0.8, 1.25),
        'materials.pom.modulus_at_0c_pa': pom['modulus_at_0c_pa'] * modulus,
        'materials.pom.modulus_slope_pa_per_k': pom['modulus_slope_pa_per_k'] * modulus,
    }
    sensors = {
        'accelerometer': {'loa_path_gain': 0.1 * _log_uniform(rng, 0.1, 10.0),
                          'loa_resonance_hz': _log_uniform(rng, 1500.0, 10000.0),
                          'loa_damping_ratio': rng.uniform(0.02, 0.1)},
        'torque_meters': {'input_offset_n_m': rng.uniform(-0.2, 0.2), 'output_offset_n_m': rng.uniform(-0.2, 0.2),
                          'input_gain': rng.uniform(0.98, 1.02), 'output_gain': rng.uniform(0.98, 1.02),
                          'input_bandwidth_hz': _log_uniform(rng, 500.0, 2000.0),
                          'output_bandwidth_hz': _log_uniform(rng, 500.0, 2000.0)},
    }
    drawn_start = 'rest' if rng.uniform() < 0.5 else 'rolling'
    loop_hz = _log_uniform(rng, 10.0, 40.0)
    # drawn after the values, so that a seed draws the same values as before forms were drawn
    drawn = {name: choices[int(rng.integers(len(choices)))] for name, choices in FORMS.items()}
    drawn.update(forms or {})
    sensors['accelerometer'].update(response=drawn['accelerometer_response'],
                                    sampling=drawn['accelerometer_sampling'])
    sensors['brake'] = {'current_time_constant_s': _log_uniform(rng, 0.05, 0.3),
                        'torque_time_constant_s': _log_uniform(rng, 0.03, 0.3),
                        'torque_fluctuation': _log_uniform(rng, 1e-4, 1e-3)}
    return BenchDraw(overrides=overrides, sensor_parameters=sensors, speed_loop_bandwidth_hz=loop_hz,
                     start=start or drawn_start, seed=int(seed), notes={'pom_modulus_scale': modulus},
                     forms=drawn)


def record(path, model, draw, operating_points, effects=None, seed=0, start=None,
           record_sensor_parameters=False, storage='mcap'):
    """Record a bag on the drawn bench with ``effects`` hidden in its pair.

    ``record_sensor_parameters`` False (default) writes no sensor parameters
    into the bag, like a recorder of another bench; True writes the drawn
    ones, like this project's recorder on that bench. A rolling start puts the
    pinion at a random angle (from ``seed``) when the encoders are zeroed.

    Returns
    -------
    float
        The pinion angle at the first sample, where the encoders were zeroed
        (0 for a start from rest) [rad]: the truth a test needs to express a
        fitted phase or tooth in the plant's frame. Never written into the bag.
    """
    start = start or draw.start
    angle = float(np.random.default_rng(seed + 7919).uniform(0.0, 2.0 * math.pi)) if start == 'rolling' else 0.0
    synthesize_bag(path, draw.plant(model, effects), operating_points, storage=storage, seed=seed,
                   sensor_parameters=draw.sensor_parameters, start=start, initial_pinion_angle_rad=angle,
                   speed_loop_bandwidth_hz=draw.speed_loop_bandwidth_hz,
                   record_sensor_parameters=record_sensor_parameters,
                   drive_loop=draw.forms.get('drive_loop', 'motor'))
    return angle
