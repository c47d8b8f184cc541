"""Where the residual above the floor lies, and which physics leaves such a trace.

What an ``unexplained`` diagnosis tells the user to look for. From the
model's residual (measured - model, nuisances fitted) at every shaft order:

* **families** above the floor (:func:`gear_model.analysis.residual.family_chi2`):
  shaft order n of one shaft, split into the order itself (n x f_shaft) and
  its sidebands around the mesh harmonics (k fm +- n f_shaft); the mesh
  harmonics, by harmonic;
* **sensors**: in the DTE, the acceleration or both (an error the encoders
  see and the accelerometer, the better sensor at those orders, does not is
  an error of the angle measurement, not a motion);
* **load scaling** between the bag's loads: the residual amplitude above the
  noise ``a ~ T^p``; p ~ 0 a geometric (load-independent) error, p ~ 1 a
  stiffness or force effect;
* **single teeth**: the wheel's residual concentrated in one tooth's mesh;
* **hints**: the registered effects whose declared signature matches (and
  how they fared), and the kinds of physics the gear literature relates to
  such a trace (Smith, *Gear Noise and Vibration*, 2003, ch. 4-6; Randall,
  *Vibration-based Condition Monitoring*, 2011, ch. 5; ISO 1328-1 for
  cumulative pitch and runout deviations).
"""
import math

import numpy as np

from gear_model.analysis import signals as analysis
from gear_model.analysis.residual import FAMILY_Z_LIMIT, family_row, order_family, order_terms

__all__ = ['locate', 'hints', 'describe', 'wheel_residual_tsa', 'wheel_tooth_energy', 'load_class',
           'TOOTH_PEAK_RATIO']

#: A wheel residual is "on one tooth" when that tooth's window holds this many times the median tooth's energy.
TOOTH_PEAK_RATIO = 4.0
#: Loads must differ by this factor for a load scaling to be measured.
MIN_LOAD_RATIO = 1.2
#: Families after the first get hints when they hold at least this share of the excess chi-square.
MIN_HINT_SHARE = 0.05


def load_class(exponent):
    """Words for the load exponent p of ``a ~ T^p`` (None: not measured)."""
    if exponent is None:
        return 'not measured (one load)'
    if exponent < -0.35:
        return 'falling with load'
    if exponent < 0.35:
        return 'independent of load'
    if exponent < 0.75:
        return 'sublinear in load'
    if exponent < 1.35:
        return 'proportional to load'
    return 'superlinear in load'


def _scaling_key(exponent):
    """The Effect.load_scaling value a measured exponent corresponds to (None: not measured)."""
    if exponent is None:
        return None
    return {'falling with load': 'inverse', 'independent of load': 'none', 'sublinear in load': 'sublinear',
            'proportional to load': 'linear', 'superlinear in load': 'superlinear'}[load_class(exponent)]


def wheel_residual_tsa(evaluation, comparison, index):
    """The DTE residual of condition ``index`` vs wheel angle (non-mesh wheel orders) [m]."""
    g = comparison.geometry
    orders = comparison.targets['full'][index].measured.orders['wheel']
    n = g.z2 * 64
    c = np.zeros(n // 2 + 1, dtype=complex)
    c[orders] = evaluation.residual[index]['dte', 'wheel']
    return np.fft.irfft(c, n=n) * n / 2.0


def wheel_tooth_energy(evaluation, comparison):
    """Energy of the wheel's DTE residual in each wheel tooth's window, summed over the conditions [m^2]."""
    z2 = comparison.geometry.z2
    return sum(analysis.split_by_tooth(wheel_residual_tsa(evaluation, comparison, i), z2) ** 2
               for i in range(len(comparison.spans['full'])))


def _load_scaling(amplitudes, torques):
    """(exponent or None, low-load amplitude, high-load amplitude) of ``a ~ T^p`` between the extreme loads."""
    torques = np.asarray(torques, float)
    lo, hi = torques.min(), torques.max()
    if hi < MIN_LOAD_RATIO * lo:
        return None, None, None
    a_lo = float(np.mean([a for a, t in zip(amplitudes, torques) if t < lo * 1.05]))
    a_hi = float(np.mean([a for a, t in zip(amplitudes, torques) if t > hi / 1.05]))
    if a_lo <= 0.0 and a_hi <= 0.0:
        return None, a_lo, a_hi
    if a_lo <= 0.0:
        return 2.0, a_lo, a_hi          # only above the noise at the higher load
    if a_hi <= 0.0:
        return -1.0, a_lo, a_hi
    return math.log(a_hi / a_lo) / math.log(hi / lo), a_lo, a_hi


def _seen_by(z_dte, z_accel):
    if z_dte > FAMILY_Z_LIMIT and z_accel > FAMILY_Z_LIMIT:
        return 'DTE and acceleration'
    if z_dte > FAMILY_Z_LIMIT:
        return 'DTE only'
    if z_accel > FAMILY_Z_LIMIT:
        return 'acceleration only'
    return 'neither sensor alone'


def locate(evaluation, comparison, families):
    """Where the residual above the floor lies (module docstring).

    Parameters
    ----------
    evaluation : gear_model.analysis.residual.Evaluation
        The model's residual (the null: nuisances fitted).
    comparison : gear_model.analysis.residual.Comparison
    families : list of dict
        :func:`gear_model.analysis.residual.family_chi2` of ``evaluation``.

    Returns
    -------
    dict
        ``families``: one dict per family above the floor (``family``, ``shaft``, ``order``
        (None for the mesh harmonics), ``z_score``, ``share_of_excess``, ``parts``
        {part: share}, ``sensors`` {'dte', 'accel'} z-scores, ``seen_by``, ``accel_better_share``,
        ``load`` {'exponent', 'class', 'torques_nm', 'amplitudes_m'}); ``wheel_tooth``:
        {'tooth', 'peak_to_median'} when the wheel residual sits on one tooth, else None.
    """
    g = comparison.geometry
    terms = order_terms(evaluation, comparison)
    torques = [s.input_torque_nm for s in comparison.spans['full']]
    above = [f for f in families if f['above_floor'] and f['family'] != 'torque balance']
    total_excess = sum(max(f['chi2'] - f['dof'], 0.0) for f in above) or 1.0
    out = []
    for fam in above:
        label = fam['family']
        shaft, order = (None, None) if label == 'mesh harmonics' else (label.split()[0], int(label.split()[-1]))
        parts, chi = {}, {'dte': [0.0, 0], 'accel': [0.0, 0]}
        accel_better, n_orders = 0, 0
        amplitudes = np.zeros(len(torques))
        for term in terms:
            z = g.z1 if term['shaft'] == 'pinion' else g.z2
            for j, o in enumerate(term['orders']):
                f = order_family(o, z)
                if (shaft is None and f != 0) or (shaft is not None and (term['shaft'] != shaft or f != order)):
                    continue
                if shaft is None:
                    part = 'mesh harmonic %d' % int(round(o / z))
                elif o == order:
                    part = '%d x f_%s' % (order, shaft)
                else:
                    part = 'sidebands fm*k +- %d f_%s' % (order, shaft)
                excess = term['chi2']['best'][j] - 2.0
                parts[part] = parts.get(part, 0.0) + excess
                for s in ('dte', 'accel'):
                    chi[s][0] += float(term['chi2'][s][j])
                    chi[s][1] += 2
                accel_better += bool(term['best_is_accel'][j])
                n_orders += 1
                amplitudes[term['index']] += term['power_dte_m2'][j] - term['noise_dte_m2'][j]
        amplitudes = np.sqrt(np.maximum(amplitudes, 0.0))
        positive = sum(max(v, 0.0) for v in parts.values()) or 1.0
        parts = {k: max(v, 0.0) / positive for k, v in sorted(parts.items(), key=lambda kv: -kv[1])
                 if v > 0.0 and max(v, 0.0) / positive >= 0.05}
        z_sensor = {s: family_row(label, c, n)['z_score'] for s, (c, n) in chi.items() if n}
        exponent, _, _ = _load_scaling(amplitudes, torques)
        out.append({'family': label, 'shaft': shaft, 'order': order, 'z_score': fam['z_score'],
                    'share_of_excess': max(fam['chi2'] - fam['dof'], 0.0) / total_excess, 'parts': parts,
                    'sensors': z_sensor, 'seen_by': _seen_by(z_sensor.get('dte', 0.0), z_sensor.get('accel', 0.0)),
                    'accel_better_share': accel_better / max(n_orders, 1),
                    'load': {'exponent': exponent, 'class': load_class(exponent), 'torques_nm': list(torques),
                             'amplitudes_m': [float(a) for a in amplitudes]}})
    energy = wheel_tooth_energy(evaluation, comparison)
    peak = float(np.max(energy) / max(np.median(energy), 1e-300))
    wheel_above = any(f['shaft'] == 'wheel' for f in out)
    tooth = {'tooth': int(np.argmax(energy)), 'peak_to_median': peak} if wheel_above and \
        peak > TOOTH_PEAK_RATIO else None
    return {'families': out, 'wheel_tooth': tooth}


def _matches(entry, family):
    """True when a signature_orders entry describes the family."""
    kind = entry[0]
    if family['shaft'] is None:
        return kind == 'mesh_order' and entry[1] >= 1
    if kind == family['shaft'] + '_order':
        return entry[1] == family['order']
    return kind == 'mesh_sideband' and entry[1] == family['shaft'] and entry[2] == family['order']


def _literature(family):
    """Kinds of physics the gear literature relates to a family's trace."""
    load = _scaling_key(family['load']['exponent'])
    geometric = load in (None, 'none')
    loaded = load in (None, 'linear', 'sublinear', 'superlinear')
    words = []
    if family['shaft'] is None:
        if geometric:
            words.append('a load-independent error at the mesh harmonics: profile deviations, tip or root relief, '
                         'a pressure-angle error')
        if loaded:
            words.append('a load-dependent change at the mesh harmonics: tooth stiffness (POM modulus, lead crowning '
                         'or misalignment narrowing the contact, flank wear, relief under load) or friction')
        return words
    n, shaft = family['order'], family['shaft']
    if geometric:
        what = {1: 'eccentricity (runout) of the %s or its seat' % shaft,
                2: 'ovality of the %s (two-lobed form, e.g. a moulded POM wheel) or a cumulative pitch '
                   'deviation with 2 waves per revolution' % shaft}.get(
            n, 'lobing or a cumulative pitch deviation with %d waves per revolution' % n)
        words.append('a load-independent error at %d x the %s order: %s' % (n, shaft, what))
    if loaded:
        words.append('a load-dependent modulation at %d x the %s order: mesh stiffness varying around the %s '
                     '(misalignment turning with the shaft, a bent shaft, non-uniform tooth thickness or wear, '
                     'damage spread over several teeth)' % (n, shaft, shaft))
    if family['seen_by'] == 'DTE only' and family['accel_better_share'] > 0.5:
        words.append('seen by the encoders only, where the accelerometer is the more sensitive sensor: an error of '
                     'the angle measurement (encoder disc eccentricity, coupling runout), not a motion of the gears; '
                     'or a transmission error an accelerometer that responds to the mesh deflection does not see '
                     '(chain form accelerometer.response = mesh_deflection)')
    if family['seen_by'] == 'acceleration only' and family['accel_better_share'] < 0.5:
        words.append('seen by the accelerometer only, where the encoders are the more sensitive sensor: a vibration '
                     'the rotation does not show (housing or bearing resonance, the accelerometer path)')
    return words


def hints(location, registry, tried=None):
    """Which physics leaves the located trace: matching registered effects and the literature's kinds.

    Parameters
    ----------
    location : dict
        :func:`locate`'s result.
    registry : dict
        name -> Effect subclass (their ``signature_orders`` and ``load_scaling``).
    tried : dict, optional
        name -> words on how the effect fared as a hypothesis.
    """
    tried = tried or {}
    out = []
    families = location['families']
    for family in [f for i, f in enumerate(families[:3]) if i == 0 or f['share_of_excess'] >= MIN_HINT_SHARE]:
        load = _scaling_key(family['load']['exponent'])
        at_orders = {name: cls for name, cls in registry.items()
                     if any(_matches(e, family) for e in cls.signature_orders)}
        matching = [name for name, cls in at_orders.items() if load is None or cls.load_scaling == load]
        for words in _literature(family):
            out.append('%s: %s' % (family['family'], words))
        if matching:
            out.append('%s: registered effects with this signature: %s' % (family['family'], ', '.join(
                '%s (%s)' % (m, tried[m]) if m in tried else m for m in matching)))
        else:
            other = ', '.join('%s (load scaling %s)' % (n, c.load_scaling) for n, c in at_orders.items())
            out.append('%s: no registered effect declares this signature%s: write one (gear-bench new-effect) '
                       'and diagnose with --effects-dir' % (family['family'], (
                           ' with this load scaling (at these orders: %s)' % other) if other else ''))
    tooth = location['wheel_tooth']
    if tooth is not None:
        out.append('wheel tooth %d holds %.0f x the median tooth\'s residual energy: a local defect of that tooth '
                   '(crack, void, local wear)' % (tooth['tooth'], tooth['peak_to_median']))
    return out


def describe(location):
    """One line per family: where, which sensor, load scaling."""
    lines = []
    for f in location['families']:
        parts = ', '.join('%s %.0f %%' % (k, 100 * v) for k, v in list(f['parts'].items())[:3])
        load = f['load']
        scaling = load['class'] if load['exponent'] is None else '%s (a ~ T^%.2f between %.3g and %.3g N m)' % (
            load['class'], load['exponent'], min(load['torques_nm']), max(load['torques_nm']))
        lines.append('%s (z %.1f, %.0f %% of the excess): %s; %s; %s' % (
            f['family'], f['z_score'], 100 * f['share_of_excess'], parts or 'spread', f['seen_by'], scaling))
    return lines
