"""Effect ``wheel_ovality``: two-lobed form error of the injection-moulded POM wheel.

Written by ``gear-bench new-effect wheel_ovality --kind excitation`` and filled
in (docs/effects.md, tutorial). Not part of the catalogue: it is loaded with
``--effects-dir docs/examples/effects`` or a model's ``effect_files``.
"""
import math

from gear_model.effects import Effect, EffectParameter


class WheelOvality(Effect):
    """A moulded POM wheel shrinks unevenly as it cools: its teeth lie on an oval.

    The teeth are displaced along the pitch circle by a cumulative pitch
    deviation with two waves per wheel revolution (ISO 1328-1, F_p; the
    long-wave form error of moulded plastic gears, e.g. Erhard, Designing
    with Plastics, 2006, ch. 13): on both flanks the transmission error is
    ``e = F sin(2 theta2 + phase)`` (Eq. 27's e(t) term at twice the wheel
    order; an angular displacement of a tooth shifts its drive and coast
    flank alike). The displaced teeth also mesh earlier or later, a phase
    modulation of the mesh stiffness. Signature: a load-independent DTE at
    2 x f_wheel and sidebands fm*k +- 2 f_wheel.
    """

    name = 'wheel_ovality'
    equations = ('Eq. 27 (e(t) term at 2 x the wheel order)', 'ISO 1328-1 (cumulative pitch deviation F_p)')
    enters = 'excitation'
    parameters = {
        'amplitude_m': EffectParameter('m', 0.0, 0.0, 1e-3,
                                       'amplitude F of the 2-per-revolution pitch deviation on the pitch circle',
                                       search=(2e-6, 1e-4)),
        'phase_rad': EffectParameter('rad', 0.0, -2 * math.pi, 2 * math.pi,
                                     'phase of e = F sin(2 theta2 + phase)'),
    }
    signature = ('a load-independent DTE at 2 x the wheel order (amplitude F) and sidebands fm*k +- 2 f_wheel '
                 'in DTE and acceleration')
    signature_orders = (('wheel_order', 2), ('mesh_sideband', 'wheel', 2))
    load_scaling = 'none'

    def apply(self, spec):
        """Add the 2-per-wheel-revolution term on both flanks; it moves the contact too."""
        amplitude, phase = self.params['amplitude_m'], self.params['phase_rad']
        if amplitude > 0.0:
            spec.add_transmission_error('wheel', 2.0, amplitude, phase, shifts_contact=True)


EFFECT = WheelOvality
