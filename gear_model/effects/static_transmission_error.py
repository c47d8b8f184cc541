"""Effect ``static_transmission_error``: the excitation e(t) at the mesh order (Eq. 27)."""
import math

from gear_model.effects.base import Effect, EffectParameter


class StaticTransmissionError(Effect):
    """Static transmission error e(t) = E cos(z1 theta1 + phase - pi/2) at the mesh order.

    The paper's excitation (Eq. 27, F_e = -m_e e''; P_h = E Omega^2 cos(Omega t)
    after Yang et al.): a sinusoid at the mesh frequency of amplitude E, the
    same on both flanks. The default amplitude is ``gear_pair.static_transmission_error_m``
    of config/gear_pair.yaml; ``phase_rad`` = pi/2 gives the paper's cosine.
    """

    name = 'static_transmission_error'
    paper = True
    equations = ('Eq. 25', 'Eq. 27', 'Eq. 30')
    enters = 'excitation'
    parameters = {
        'amplitude_m': EffectParameter('m', None, 0.0, 1e-3,
                                       'amplitude E of e(t); default gear_pair.static_transmission_error_m'),
        'phase_rad': EffectParameter('rad', math.pi / 2, -2 * math.pi, 2 * math.pi,
                                     'phase of e(t) = E sin(z1 theta1 + phase)'),
    }
    signature = 'energy at the mesh frequency fm (mesh order 1), independent of load'
    signature_orders = (('mesh_order', 1),)
    load_scaling = 'none'

    def apply(self, spec):
        """Add the mesh-order term to the transmission error."""
        amplitude = self.params['amplitude_m']
        if amplitude is None:
            amplitude = spec.params.static_transmission_error_m
        if amplitude > 0.0:
            spec.add_transmission_error('pinion', spec.geometry.z1, amplitude,
                                        self.params['phase_rad'])


EFFECT = StaticTransmissionError
