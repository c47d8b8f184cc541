"""Effect ``pinion_ovality``: a two-lobed pinion (test data: a user effect the catalogue lacks).

A user-written effect of two parameters whose signature is twice the pinion
order (issue 17 item 5: such an effect was swept to a wrong phase, ranked 8th
and never refined). Used by test/test_diagnosis.py through a user's path:
a file loaded like ``--effects-dir``.
"""
import math

from gear_model.effects import Effect, EffectParameter


class PinionOvality(Effect):
    """The pinion's teeth lie on an oval: ``e = F sin(2 theta1 + phase)`` on both flanks (Eq. 27's e(t)
    term at twice the pinion order, a cumulative pitch deviation with two waves, ISO 1328-1)."""

    name = 'pinion_ovality'
    equations = ('Eq. 27 (e(t) term at 2 x the pinion order)', 'ISO 1328-1 (cumulative pitch deviation F_p)')
    enters = 'excitation'
    parameters = {
        'amplitude_m': EffectParameter('m', 0.0, 0.0, 1e-3, 'amplitude F of the 2-per-revolution deviation',
                                       search=(1e-6, 5e-5)),
        'phase_rad': EffectParameter('rad', 0.0, -2 * math.pi, 2 * math.pi, 'phase of e = F sin(2 theta1 + phase)'),
    }
    signature = 'a load-independent DTE at 2 x the pinion order (amplitude F)'
    signature_orders = (('pinion_order', 2),)
    load_scaling = 'none'

    def apply(self, spec):
        """Add the 2-per-pinion-revolution term on both flanks."""
        if self.params['amplitude_m'] > 0.0:
            spec.add_transmission_error('pinion', 2.0, self.params['amplitude_m'], self.params['phase_rad'])


EFFECT = PinionOvality
