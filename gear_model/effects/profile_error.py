"""Effect ``profile_error``: tooth profile deviations as transmission-error harmonics."""
import math

from gear_model.effects.base import Effect, EffectParameter
from gear_model.physics.parameters import ParameterError


class ProfileError(Effect):
    """Profile (involute) errors repeated on every tooth: e(t) harmonics at mesh orders 1..n.

    ``e = sum_k a_k sin(k z1 theta1 + phi_k)`` (k = 1..n), the same on both flanks
    (the back flank's own errors are not identified on a loaded bench). Typical of
    moulding shrinkage of POM teeth (pressure-angle and tip-relief-like deviations).
    Geometric: the DTE amplitudes do not depend on the load.
    """

    name = 'profile_error'
    equations = ('Eq. 27 (e(t) harmonics)',)
    enters = 'excitation'
    parameters = {
        'amplitudes_m': EffectParameter('m', (1.0e-6,), 0.0, 1e-4,
                                        'a_k, amplitude at mesh harmonic k = 1..n', max_length=20,
                                        search=(3e-7, 3e-5)),   # moulded POM form deviation
        'phases_rad': EffectParameter('rad', (0.0,), -2 * math.pi, 2 * math.pi,
                                      'phi_k, phase at mesh harmonic k', max_length=20),
    }
    signature = 'energy at the named mesh harmonics k x fm, independent of load'
    signature_orders = (('mesh_order', 1), ('mesh_order', 2), ('mesh_order', 3))
    load_scaling = 'none'

    def check(self, values):
        """amplitudes_m and phases_rad must have the same length."""
        if len(values['amplitudes_m']) != len(values['phases_rad']):
            raise ParameterError('effects.profile_error.phases_rad', list(values['phases_rad']),
                                 'one phase per amplitude ({} amplitudes given)'.format(
                                     len(values['amplitudes_m'])))

    def apply(self, spec):
        """Add one transmission-error term per non-zero harmonic."""
        for k, (amp, phase) in enumerate(zip(self.params['amplitudes_m'],
                                             self.params['phases_rad']), start=1):
            if amp > 0.0:
                spec.add_transmission_error('pinion', k * spec.geometry.z1, amp, phase)


EFFECT = ProfileError
