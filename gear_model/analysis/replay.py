"""Replay a model on measured data, locked to the encoders.

The first step of every comparison (compare, calibrate, diagnose): drive
the model with what the bench measured during one operating condition and
record what the model predicts.

* **Motion**: the model's pinion follows the measured pinion angle, smoothed
  far below the shaft orders (``REFERENCE_BAND_WHEEL_ORDERS`` of the wheel
  frequency, so no measured vibration leaks into the prediction), through a
  speed loop with integral action on the angle error
  (:class:`gear_model.physics.dynamics.PlantStepper` with ``angle_lock``). Whatever the
  torque balance (friction the model lacks, a torque meter's offset or span
  error) the replayed angle stays on the encoder angle: no drift of the mesh
  phase. :attr:`Replay.angle_error_rms_rad` says how well it held
  (``ANGLE_LOCK_LIMIT_RAD``, 1 % of a mesh pitch).
* **Torques**: the measured torques corrected by the measurement chain
  (``(T_meas - offset) / gain``, :class:`gear_model.bench.chain.MeasurementChain`),
  low-passed like the reference: the input torque is the loop's
  feed-forward, the output torque the wheel load.
* **Start**: in steady rolling (static equilibrium) at the measured angle, a
  pre-roll before the condition so that the loop has settled when it starts.

The replay returns the model's exact shaft angles, DTE and mesh
acceleration: no sensor noise or quantization is added (noise cannot be
predicted; the comparison's floor accounts for the measured noise) and the
accelerometer path is applied in the order domain by the comparison
(:mod:`gear_model.analysis.signature`).
"""
import math
from dataclasses import dataclass

import numpy as np

from gear_model.analysis import signals as an
from gear_model.physics.dynamics import CHANNELS, PlantStepper
from gear_model.physics.geometry import GearGeometry

__all__ = ['Replay', 'replay', 'measured_loss_torque_nm', 'angle_lock_warning', 'REFERENCE_BAND_WHEEL_ORDERS',
           'ANGLE_LOCK_LIMIT_RAD', 'PREROLL_S']

#: Band of the speed reference and torque feed-forward, as a fraction of the wheel frequency.
REFERENCE_BAND_WHEEL_ORDERS = 0.4
#: The replayed pinion angle must stay within this RMS of the encoder angle [rad]:
#: 1 % of a mesh pitch of the 21-tooth pinion (2 pi / 21 = 0.30 rad).
ANGLE_LOCK_LIMIT_RAD = 0.003
#: Replayed before the condition's first sample (when the measurement has it) [s].
PREROLL_S = 0.1

_COL = {name.split('[')[0]: i for i, name in enumerate(CHANNELS)}


@dataclass(frozen=True)
class Replay:
    """A model replayed on one segment (exact model signals, no sensor chain applied).

    Attributes
    ----------
    time_s : ndarray
        Sample times in the measurement's time base [s] (the segment's samples).
    sample_rate_hz : float
    pinion_angle_rad, wheel_angle_rad : ndarray
        Model shaft angles [rad], in the measurement's angle frame.
    dte_m : ndarray
        Model DTE ``rb1 theta1 - rb2 theta2`` [m].
    dte_accel_m_s2 : ndarray
        Model mesh acceleration (second derivative of the DTE) [m/s^2], what
        the accelerometer path is excited by (chain response ``relative_acceleration``).
    deflection_accel_m_s2 : ndarray
        Second derivative of the mesh deflection ``dte - e`` [m/s^2] (response ``mesh_deflection``).
    dte_accel_point_m_s2 : ndarray
        The mesh acceleration at the sample instant [m/s^2] (sampling ``point``).
    input_torque_nm, output_torque_nm : ndarray
        Model shaft torques [N m] (the torque in the input shaft at its meter, the brake's on the
        wheel). With a compliant input shaft (``input_shaft_compliance``) the input torque is the
        shaft's, ``k_s`` x its twist; with a rigid one the model does not resolve what the meter sees
        above the drive's speed loop (it depends on the bench's drive, not on the pair): the replay's
        drive torque low-passed like its reference (:data:`REFERENCE_BAND_WHEEL_ORDERS`).
    reference_angle_rad : ndarray
        The smoothed encoder angle the pinion followed [rad].
    gear_ratio : float
        z2 / z1.
    input_torque_resolved : bool
        True with a compliant input shaft (its input torque predicts the meter at the shaft
        orders); False with a rigid one (the low-passed drive torque: no prediction there).
    """

    time_s: np.ndarray
    sample_rate_hz: float
    pinion_angle_rad: np.ndarray
    wheel_angle_rad: np.ndarray
    dte_m: np.ndarray
    dte_accel_m_s2: np.ndarray
    deflection_accel_m_s2: np.ndarray
    dte_accel_point_m_s2: np.ndarray
    input_torque_nm: np.ndarray
    output_torque_nm: np.ndarray
    reference_angle_rad: np.ndarray
    gear_ratio: float
    input_torque_resolved: bool = True

    @property
    def angle_error_rms_rad(self):
        """RMS of the replayed pinion angle minus the smoothed encoder angle [rad]."""
        return float(np.sqrt(np.mean((self.pinion_angle_rad - self.reference_angle_rad) ** 2)))

    @property
    def angle_locked(self):
        """True when :attr:`angle_error_rms_rad` is within ``ANGLE_LOCK_LIMIT_RAD``."""
        return self.angle_error_rms_rad <= ANGLE_LOCK_LIMIT_RAD

    @property
    def loss_torque_nm(self):
        """Mean input torque minus the output torque referred to the input (z1/z2) [N m]."""
        return float(np.mean(self.input_torque_nm) - np.mean(self.output_torque_nm) / self.gear_ratio)


def replay(model, measurement, segment, chain, refinement=1):
    """Drive ``model`` with the measured inputs of ``segment`` (module docstring).

    Parameters
    ----------
    model : GearPairModel
    measurement : gear_model.analysis.measurement.Measurement
    segment : gear_model.analysis.measurement.Segment
    chain : gear_model.bench.chain.MeasurementChain
        Torque-meter offsets and spans applied to the measured torques.
    refinement : int
        RK4 steps per sample x this (>1: to measure the integrator's own error).

    Returns
    -------
    Replay
    """
    m = measurement
    sl = m.segment_slice(segment)
    fs = m.sample_rate_hz
    pre = min(int(round(PREROLL_S * fs)), sl.start)
    full = slice(sl.start - pre, sl.stop)
    g = GearGeometry.from_parameters(model.params)
    wheel_hz = max(segment.pinion_speed_rpm / 60.0 * g.z1 / g.z2, 0.5)
    band = REFERENCE_BAND_WHEEL_ORDERS * wheel_hz
    theta_ref = an.smooth_encoder_angle(m.pinion_angle_rad[full], fs, band, m.counts_per_rev)
    speed_ref = np.gradient(theta_ref) * fs
    torque_in, torque_out = chain.true_torques(m.input_torque_nm[full], m.output_torque_nm[full])
    drive_ff = an.lowpass_zero_phase(torque_in, fs, band)
    load = np.clip(an.lowpass_zero_phase(torque_out, fs, band), 0.0, None)
    input_torque = float(np.mean(torque_in[pre:]))
    stepper = PlantStepper(model, fs, input_torque_nm=max(input_torque, 1e-3),
                           pinion_speed_rpm=segment.pinion_speed_rpm,
                           initial_pinion_angle_rad=float(theta_ref[0]), angle_lock=True)
    if refinement != 1:
        stepper = PlantStepper(model, fs, input_torque_nm=max(input_torque, 1e-3),
                               pinion_speed_rpm=segment.pinion_speed_rpm, substeps=stepper.substeps * refinement,
                               initial_pinion_angle_rad=float(theta_ref[0]), angle_lock=True)
    plant = stepper.advance(theta_ref.size, drive_ff, load, speed_ref)
    shaft_torque = plant[:, _COL['input_torque']]
    resolved = stepper.spec.motor_inertia_kg_m2 > 0.0
    if not resolved:
        shaft_torque = an.lowpass_zero_phase(shaft_torque, fs, band)
    shaft_torque = shaft_torque[pre:]
    plant = plant[pre:]
    out = Replay(time_s=m.time_s[sl], sample_rate_hz=fs,
                 pinion_angle_rad=plant[:, _COL['pinion_angle']], wheel_angle_rad=plant[:, _COL['wheel_angle']],
                 dte_m=plant[:, _COL['dte']], dte_accel_m_s2=plant[:, _COL['dte_accel']],
                 deflection_accel_m_s2=plant[:, _COL['deflection_accel']],
                 dte_accel_point_m_s2=plant[:, _COL['dte_accel_point']],
                 input_torque_nm=shaft_torque, output_torque_nm=plant[:, _COL['output_torque']],
                 reference_angle_rad=theta_ref[pre:], gear_ratio=g.z2 / g.z1, input_torque_resolved=resolved)
    return out


def measured_loss_torque_nm(measurement, segment, chain, z1, z2):
    """Measured input torque minus the output torque referred to the input, chain-corrected [N m]."""
    sl = measurement.segment_slice(segment)
    t_in, t_out = chain.true_torques(measurement.input_torque_nm[sl], measurement.output_torque_nm[sl])
    return float(np.mean(t_in) - np.mean(t_out) * z1 / z2)


def angle_lock_warning(angle_error_rms_rad, z1):
    """Warning text when a replay did not hold the encoder angle (else '')."""
    if angle_error_rms_rad <= ANGLE_LOCK_LIMIT_RAD:
        return ''
    return ('the replayed pinion angle is %.3g rad RMS off the encoder angle (limit %.3g rad = %.1f %% of a '
            'mesh pitch): the comparison at the mesh orders is not reliable' % (
                angle_error_rms_rad, ANGLE_LOCK_LIMIT_RAD, 100 * ANGLE_LOCK_LIMIT_RAD * z1 / (2 * math.pi)))
