"""Effect ``input_shaft_compliance``: servo/reducer-side inertia on a torsionally elastic shaft."""
import math

from gear_model.effects.base import Effect, EffectParameter

#: ASSUMED: the highest bandwidth of the bench's speed loop [Hz] (a PLC servo speed loop, 10-40 Hz), with
#: a critically damped PI, gain 2 omega_c J on the drive train's inertia J (as the bench plant's loop).
SPEED_LOOP_BANDWIDTH_MAX_HZ = 40.0


class InputShaftCompliance(Effect):
    """Extra torsional DOF motor_angle between the drive torque and the pinion.

    The paper takes the shafts rigid (section 4.1). On the bench the servo rotor and
    the 5:1 reducer (inertia I_m referred to the gear input shaft) drive the pinion
    through a coupling and the torque meter, a torsional spring k_s with damper c_s::

        I_m theta_m'' = T_drive - T_in,   T_in = k_s (theta_m - theta1) + c_s (theta_m' - theta1')

    and T_in replaces the drive torque in the pinion equation (Eq. 25). Below the mesh
    resonance the mesh is stiff, so the shaft mode sees the pinion-side inertia
    I_p = I1 + I2 (z1/z2)^2: f_s = sqrt(k_s (1/I_m + 1/I_p)) / 2 pi, and c_s follows
    from ``damping_ratio`` = c_s / (2 sqrt(k_s I_r)), I_r = I_m I_p / (I_m + I_p). Default
    I_m: ECMA-C20807S rotor 1.13e-4 kg m^2 x 5^2 plus the reducer, about 3e-3 kg m^2.

    A bag sees I_m only through ``1/I_m + 1/I_p`` with I_p ~ 4-6e-4 << I_m: the mode
    frequency, not I_m. The diagnosis therefore fits I_m with the datasheet's value as
    a prior (3e-3 kg m^2, 40 % sd: rotor inertia x 25 plus a reducer of 0.5-3e-3), so that
    k_s comes out of the mode frequency within the prior's share of the sum (~5 %).

    The fitted ``damping_ratio`` is the mode's damping as the bag shows it, which holds the
    bench's speed loop's share (:meth:`loop_damping_ratio`): the replay's loop holds the
    drive train's rigid-body angle and leaves the mode alone, the bench's does not. Closed on
    the pinion, across the shaft, the loop takes damping off the mode (up to ~0.1 at 40 Hz:
    measured on drawn benches, fitted 0.017 for 0.081), closed on the motor it adds a little.
    The DAQ cannot tell where it closes, so that span is the damping's :meth:`form_uncertainty`.
    """

    name = 'input_shaft_compliance'
    equations = ('Eq. 25 (extra DOF)',)
    enters = 'dof'
    parameters = {
        'motor_inertia_kg_m2': EffectParameter('kg m^2', 3.0e-3, 1e-6, 1.0,
                                               'servo + reducer inertia referred to the input shaft',
                                               search=(3e-4, 3e-2), prior=(3.0e-3, 0.4)),
        'shaft_stiffness_n_m_per_rad': EffectParameter('N m/rad', 2.0e3, 1.0, 1e7,
                                                       'torsional stiffness coupling + shaft',
                                                       search=(2e2, 2e5)),
        # searched down to 0.002: a loop closed on the pinion leaves the mode that little (class docstring)
        'damping_ratio': EffectParameter('-', 0.05, 0.0, 1.0, 'damping ratio of the shaft mode',
                                         search=(0.002, 0.5)),
    }
    signature = ('a new torsional resonance f_s = sqrt(k_s (1/I_m + 1/I_p)) / 2pi: mesh harmonics '
                 'near f_s are amplified in DTE, acceleration and the input torque; a pinion-side '
                 'speed fluctuation; amplitudes proportional to load')
    signature_orders = (('resonance', 'input_shaft'),)
    load_scaling = 'linear'

    @staticmethod
    def pinion_side_inertia_kg_m2(spec):
        """I_p = I1 + I2 (z1/z2)^2 [kg m^2]: pinion plus wheel through a rigid mesh."""
        ratio = spec.geometry.z1 / spec.geometry.z2
        return spec.pinion_inertia_kg_m2 + spec.wheel_inertia_kg_m2 * ratio ** 2

    def natural_frequency_hz(self, spec):
        """f_s = sqrt(k_s (1/I_m + 1/I_p)) / 2 pi [Hz] of the input-shaft mode."""
        p = self.params
        i_p = self.pinion_side_inertia_kg_m2(spec)
        return math.sqrt(p['shaft_stiffness_n_m_per_rad'] * (
            1.0 / p['motor_inertia_kg_m2'] + 1.0 / i_p)) / (2.0 * math.pi)

    def critical_damping_n_m_s_per_rad(self, spec):
        """``2 sqrt(k_s I_r)``, ``I_r = I_m I_p / (I_m + I_p)``: the shaft mode's critical damping [N m s/rad]."""
        p = self.params
        i_m, i_p = p['motor_inertia_kg_m2'], self.pinion_side_inertia_kg_m2(spec)
        return 2.0 * math.sqrt(p['shaft_stiffness_n_m_per_rad'] * i_m * i_p / (i_m + i_p))

    def loop_damping_ratio(self, spec, loop_bandwidth_hz, drive_loop):
        """Damping ratio a speed loop of ``loop_bandwidth_hz`` adds to the shaft mode [-].

        Its proportional gain ``K = 2 omega_c (I_m + I_p)`` acts on the motor, on the speed of the
        motor (``drive_loop`` 'motor', collocated: ``+K (I_p / (I_m + I_p))^2``) or of the pinion
        ('pinion': ``-K I_m I_p / (I_m + I_p)^2``, across the shaft), over the mode's
        ``2 sqrt(k_s I_r)``.
        """
        i_m, i_p = self.params['motor_inertia_kg_m2'], self.pinion_side_inertia_kg_m2(spec)
        gain = 2.0 * (2.0 * math.pi * loop_bandwidth_hz) * (i_m + i_p)
        share = (i_p / (i_m + i_p)) ** 2 if drive_loop == 'motor' else -i_m * i_p / (i_m + i_p) ** 2
        return gain * share / self.critical_damping_n_m_s_per_rad(spec)

    def form_uncertainty(self, spec):
        """The damping's sd from where the bench's speed loop closes (class docstring): half the span
        between the loop at :data:`SPEED_LOOP_BANDWIDTH_MAX_HZ` on the pinion and on the motor."""
        span = (self.loop_damping_ratio(spec, SPEED_LOOP_BANDWIDTH_MAX_HZ, 'motor')
                - self.loop_damping_ratio(spec, SPEED_LOOP_BANDWIDTH_MAX_HZ, 'pinion'))
        return {'damping_ratio': 0.5 * span}

    def apply(self, spec):
        """Switch on the motor DOF with its inertia, stiffness and damping."""
        p = self.params
        spec.shaft_damping_n_m_s_per_rad = p['damping_ratio'] * self.critical_damping_n_m_s_per_rad(spec)
        spec.motor_inertia_kg_m2 = p['motor_inertia_kg_m2']
        spec.shaft_stiffness_n_m_per_rad = p['shaft_stiffness_n_m_per_rad']


EFFECT = InputShaftCompliance
