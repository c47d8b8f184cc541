"""Effect ``pinion_runout``: eccentricity of the pinion (once-per-pinion-revolution error)."""
import math

from gear_model.effects.base import Effect, EffectParameter


class PinionRunout(Effect):
    """Pinion eccentricity e: its centre orbits the bearing axis once per revolution.

    The displacement d of the pinion centre projected on the driving line of action
    gives the transmission error ``e_d = e sin(theta1 + phase)``; projected on the
    back-flank line of action (mirror image about the centre line) it gives
    ``e_b = e sin(theta1 + phase - 2 alpha_w)``. The difference of the two is the
    centre-distance modulation: the backlash varies by 2 e sin(alpha_w) cos(theta1 +
    phase - alpha_w) (normal backlash change 2 da sin(alpha_w)), which matters only when the
    teeth separate. Contact-ratio and pressure-angle changes (second order in e/a)
    are neglected. The displacement along the line of action also moves the pinion's
    involutes, i.e. the contact positions: the kernel evaluates the stiffness at the
    pair phase theta1 - e_d/rb1, a phase modulation of k(theta1) with index z1 e/rb1.
    The geometric error adds a load-independent DTE at the pinion order and the
    modulation puts sidebands fm*k +- f_pinion into DTE and acceleration (Smith,
    Gear Noise and Vibration, ch. 4).

    Forms (``contact_shift``): 1 as above; 0 the runout is a transmission error
    only, the mesh stiffness keeps its phase (a model that adds the eccentricity
    to the TE without moving the involutes, or a runout of the pinion's seat
    that the tooth contact follows): no sidebands.
    """

    name = 'pinion_runout'
    equations = ('Eq. 27 (e(t) term)', 'Eq. 29 (backlash modulation)')
    enters = 'excitation'
    parameters = {
        'eccentricity_m': EffectParameter('m', 2.0e-5, 0.0, 5.0e-4, 'pinion centre eccentricity e',
                                     search=(2e-6, 1.5e-4)),   # hobbed steel pinion
        'phase_rad': EffectParameter('rad', 0.0, -2 * math.pi, 2 * math.pi,
                                     'phase of e_d = e sin(theta1 + phase) on the driving flank'),
        'contact_shift': EffectParameter('-', 1, 0, 1, 'form: 1 = the eccentric gear carries its involutes '
                                         '(the contact moves along the profile: sidebands fm*k +- f_pinion), '
                                         '0 = a transmission error only (no sidebands)', integer=True, form=True),
    }
    signature = ('DTE at the pinion shaft order (1x f_pinion) of amplitude e, independent of '
                 'load; sidebands fm*k +- f_pinion in acceleration and DTE')
    signature_orders = (('pinion_order', 1), ('mesh_sideband', 'pinion', 1))
    load_scaling = 'none'

    def apply(self, spec):
        """Add the once-per-revolution term on both flanks (back flank shifted by -2 alpha_w)."""
        ecc, phase = self.params['eccentricity_m'], self.params['phase_rad']
        if ecc > 0.0:
            alpha_w = spec.geometry.working_pressure_angle_rad
            spec.add_transmission_error('pinion', 1.0, ecc, phase, ecc, phase - 2.0 * alpha_w,
                                        shifts_contact=bool(self.params['contact_shift']))


EFFECT = PinionRunout
