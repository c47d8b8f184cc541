"""Effect ``wheel_runout``: eccentricity of the POM wheel (once-per-wheel-revolution error)."""
import math

from gear_model.effects.base import Effect, EffectParameter


class WheelRunout(Effect):
    """Wheel eccentricity e: its centre orbits the bearing axis once per wheel revolution.

    As for ``pinion_runout`` (projection of the centre displacement on both lines of
    action, the wheel turning the other way): ``e_d = e sin(theta2 + phase)`` on the
    driving flank and ``e_b = e sin(theta2 + phase + 2 alpha_w)`` on the back flank;
    the difference is the centre-distance (backlash) modulation 2 e sin(alpha_w).
    The wheel's base-circle tangent point, tip-circle start of contact A and involutes
    move with it, so the contact position relative to the (dominant, POM) wheel tooth
    shifts by -e_d: the kernel evaluates the pair stiffness at theta1 - e_d/rb1
    (phase modulation of the mesh stiffness, sidebands fm*k +- f_wheel).
    Moulded POM wheels typically run out by 10-50 um.

    Forms (``contact_shift``): 1 as above; 0 a transmission error only (no
    sidebands), as for ``pinion_runout``.
    """

    name = 'wheel_runout'
    equations = ('Eq. 27 (e(t) term)', 'Eq. 29 (backlash modulation)')
    enters = 'excitation'
    parameters = {
        'eccentricity_m': EffectParameter('m', 2.0e-5, 0.0, 5.0e-4, 'wheel centre eccentricity e',
                                     search=(2e-6, 1.5e-4)),   # moulded POM wheel
        'phase_rad': EffectParameter('rad', 0.0, -2 * math.pi, 2 * math.pi,
                                     'phase of e_d = e sin(theta2 + phase) on the driving flank'),
        'contact_shift': EffectParameter('-', 1, 0, 1, 'form: 1 = the eccentric gear carries its involutes '
                                         '(the contact moves along the profile: sidebands fm*k +- f_wheel), '
                                         '0 = a transmission error only (no sidebands)', integer=True, form=True),
    }
    signature = ('DTE at the wheel shaft order (1x f_wheel = f_pinion z1/z2) of amplitude e, '
                 'independent of load; sidebands fm*k +- f_wheel')
    signature_orders = (('wheel_order', 1), ('mesh_sideband', 'wheel', 1))
    load_scaling = 'none'

    def apply(self, spec):
        """Add the once-per-wheel-revolution term on both flanks (back flank +2 alpha_w)."""
        ecc, phase = self.params['eccentricity_m'], self.params['phase_rad']
        if ecc > 0.0:
            alpha_w = spec.geometry.working_pressure_angle_rad
            spec.add_transmission_error('wheel', 1.0, ecc, phase, ecc, phase + 2.0 * alpha_w,
                                        shifts_contact=bool(self.params['contact_shift']))


EFFECT = WheelRunout
