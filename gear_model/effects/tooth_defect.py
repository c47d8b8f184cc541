"""Effect ``tooth_defect``: local stiffness loss of one named wheel tooth."""
from gear_model.effects.base import Effect, EffectParameter
from gear_model.physics.parameters import ParameterError


#: loss_zone -> the share of the engagement (start, end) over which the loss acts.
LOSS_ZONES = {0: (0.0, 1.0), 1: (0.0, 0.5), 2: (0.5, 1.0)}


class ToothDefect(Effect):
    """One POM wheel tooth is softer (crack, wear, moulding void, local overheating).

    Every tooth pair that uses wheel tooth ``wheel_tooth`` (pair j with
    j mod z2 = wheel_tooth, docs/design.md) has its stiffness multiplied by
    ``1 - stiffness_loss`` along its whole engagement (Eqs. 12-13 with a local
    factor, as in crack models of the potential-energy literature, e.g. Chaari
    et al. 2009). The mesh deflects more while that tooth carries load: a DTE event
    once per wheel revolution whose size scales with load.

    Forms (``loss_zone``): the loss over the pair's whole engagement (0), or over
    its first (1) or second (2) half only: a root crack softens the tooth most
    while the contact is near its tip, which on the driven wheel is the start of
    the engagement (:data:`LOSS_ZONES`, windows ramped over 5 % of the engagement).
    """

    name = 'tooth_defect'
    equations = ('Eq. 12', 'Eq. 13 (local factor on one pair)')
    enters = 'stiffness'
    parameters = {
        'wheel_tooth': EffectParameter('-', 0, 0, 999, 'index of the defective wheel tooth, '
                                       '0..z2-1 (tooth 0 meets pinion tooth 0 at theta1 = 0)',
                                       integer=True),
        'stiffness_loss': EffectParameter('-', 0.3, 0.0, 0.95,
                                          'fraction of the pair stiffness lost on that tooth',
                                          search=(0.03, 0.9)),
        'loss_zone': EffectParameter('-', 0, 0, 2, 'form: where along the engagement the loss acts: 0 its '
                                     'whole engagement, 1 its first half (contact on the outer half of the '
                                     'wheel tooth, where a root crack bends it most), 2 its second half',
                                     integer=True, form=True),
    }
    signature = ('a DTE/acceleration event once per wheel revolution while the tooth meshes: '
                 'a comb at the wheel orders (k x f_wheel) and wheel-order sidebands around the '
                 'mesh harmonics; amplitude proportional to load')
    signature_orders = (('wheel_order', 1), ('wheel_order', 2), ('wheel_order', 3),
                        ('mesh_sideband', 'wheel', 1))
    load_scaling = 'linear'

    def apply(self, spec):
        """Scale that wheel tooth's factor; the tooth index must exist (< z2)."""
        tooth = self.params['wheel_tooth']
        z2 = spec.geometry.z2
        if tooth >= z2:
            raise ParameterError('effects.tooth_defect.wheel_tooth', tooth,
                                 'a wheel tooth index in [0, {}] (z2 = {})'.format(z2 - 1, z2))
        factors = spec.wheel_tooth_factor.copy()
        factors[tooth] *= 1.0 - self.params['stiffness_loss']
        spec.wheel_tooth_factor = factors
        spec.tooth_factor_window = LOSS_ZONES[self.params['loss_zone']]


EFFECT = ToothDefect
