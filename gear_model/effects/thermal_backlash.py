"""Effect ``thermal_backlash``: backlash change of the warm gears (Eq. 26)."""
from gear_model.physics.clearance import actual_backlash_m, thermal_backlash_change_m
from gear_model.effects.base import Effect


class ThermalBacklash(Effect):
    """Thermal change delta_b of the backlash, b_act = b + delta_b (Eq. 26).

    The temperature rise dT = T_root - T_ambient of Eq. 1 at the operating point
    expands both gears. The model uses :func:`gear_model.physics.clearance.thermal_backlash_change_m`:
    at a fixed centre distance the warm teeth *close* the backlash,
    delta_b = -2 sin(alpha_w) dT (lambda1 r1 + lambda2 r2) (the printed Eq. 26 has the
    opposite sign, see gear_model.physics.clearance.py and docs/assumptions.md). A backlash
    closed to <= 0 (jammed gears) is refused with ParameterError. Needs ``backlash``.
    """

    name = 'thermal_backlash'
    paper = True
    equations = ('Eq. 1', 'Eq. 26', 'Eq. 29')
    enters = 'backlash'
    requires = ('backlash',)
    signature = ('shifts the mean DTE by delta_b/2 (load dependent through the temperature); '
                 'changes the load at which the teeth separate; no new orders')
    signature_orders = (('mesh_order', 0),)
    load_scaling = 'linear'

    def apply(self, spec):
        """Set delta_b from the root temperature of the operating point."""
        rise_k = spec.mesh.temperature_c - spec.params.temperature.ambient_c
        actual_backlash_m(spec.params, spec.geometry, rise_k)   # raises if the gears jam
        spec.thermal_backlash_m = thermal_backlash_change_m(spec.params, spec.geometry, rise_k)


EFFECT = ThermalBacklash
