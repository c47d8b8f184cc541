"""Effect ``sliding_friction``: Coulomb friction on the flanks, reversing at the pitch point."""
from gear_model.effects.base import Effect, EffectParameter


class SlidingFriction(Effect):
    """Sliding friction mu*F_j on each driving-flank pair j, reversing at the pitch point.

    The friction force acts perpendicular to the line of action at the contact point C_j,
    opposing the sliding velocity v_s = w1 |N1 C_j| - w2 |N2 C_j|, which changes sign at
    the pitch point. Its moments about the gear centres have the arms |N1 C_j| and
    |N2 C_j| (He, Gunda & Singh, J. Sound Vib. 301 (2007) 927-949)::

        T_f1 = -mu sum_j F_j sgn(v_s,j) |N1 C_j|,   T_f2 = +mu sum_j F_j sgn(v_s,j) |N2 C_j|

    with F_j = F k_j / k the load share of pair j; ``sgn`` is regularised as
    ``tanh(v_s / 0.02 m/s)`` (:data:`gear_model.physics.dynamics.FRICTION_REGULARISATION_M_S`:
    the reversal takes ~0.1 ms at 600 rpm instead of one integration step, whose
    position on the sampling grid would otherwise leave an artefact at non-mesh
    orders of the acceleration). The dissipated power
    -mu sum F_j |v_s,j| is never positive. Back-flank (rattle) contacts are taken frictionless.
    The default mu is ``temperature.friction_coefficient`` of config/gear_pair.yaml
    (the same dry-running mu VDI 2736 uses for the heat, Eq. 1).
    """

    name = 'sliding_friction'
    equations = ('Eq. 25 (extra torques)', 'He, Gunda & Singh 2007')
    enters = 'force'
    parameters = {
        'friction_coefficient': EffectParameter(
            '-', None, 0.0, 0.6, 'Coulomb friction coefficient mu; default '
            'temperature.friction_coefficient', search=(0.05, 0.5)),   # dry steel-POM
    }
    signature = ('a torque step at each pitch-point passage (once per tooth): mesh harmonics '
                 '(mainly 1x and 2x fm) in DTE, acceleration and both shaft torques; the '
                 'drive torque rises by the friction loss; amplitude proportional to load')
    signature_orders = (('mesh_order', 1), ('mesh_order', 2), ('mesh_order', 3), ('torque', 'loss'))
    load_scaling = 'linear'

    def apply(self, spec):
        """Set the friction coefficient of the kernel."""
        mu = self.params['friction_coefficient']
        spec.friction_coefficient = spec.params.temperature.friction_coefficient if mu is None else mu


EFFECT = SlidingFriction
