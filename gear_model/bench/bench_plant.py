"""The bench's plant without ROS: a PlantStepper whose stiffness follows the running load.

The ``gear_pair`` node (plant and predictor mode) integrates exactly this, so
an offline replay of a run's drive/brake commands reproduces ``truth/plant``
bit for bit, and :mod:`gear_bench.bags.synthesis` produces the bench's numbers
without ROS.
"""
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from gear_model.bench.actuators import RPM_TO_RAD_S
from gear_model.physics.dynamics import (CHANNELS, DEFAULT_SPEED_LOOP_BANDWIDTH_HZ, STATE_KEYS, PlantStepper,
                                         static_rolling_state)
from gear_model.physics.parameters import ParameterError

__all__ = ['BenchPlant', 'MIN_OPERATING_TORQUE_NM', 'MIN_OPERATING_SPEED_RPM', 'BEARING_DRAG_NM', 'REBUILD_DELAY_S']

#: Smallest torque / speed the stiffness is built for (the model needs > 0).
MIN_OPERATING_TORQUE_NM = 0.1
MIN_OPERATING_SPEED_RPM = 1.0
#: Bearing, seal and windage drag of the bench's shafts, referred to the wheel [N m]: what brings an
#: unloaded bench to rest. Its source: the SKF model of a deep-groove ball bearing's frictional moment,
#: M = 0.5 mu P d with mu = 0.0015, gives ~3e-3 N m per bearing of the 20 mm shafts at the mesh's
#: bearing loads; eight bearings (two per gear shaft and per torque meter) and their seals, an assumption,
#: make 0.05 N m; windage (~rho w^2 r^5, 1e-5 N m at 800 rpm) is negligible. It acts with the brake's
#: torque on the wheel (-T tanh(w2 / 0.5 rad/s), so it never drives), so the output torque meter reads it.
BEARING_DRAG_NM = 0.05
#: Bench time between the end of the window that asks for a new stiffness and the sample it is used
#: from [s]. The stiffness is built meanwhile in a thread (the potential-energy integrals take 10-20 ms,
#: one or two 10 ms blocks: built in line they made a real-time plant lag its first 1.5 s, while the
#: start-up ramp rebuilt it every window); the plant waits for it there, so the result does not
#: depend on how fast the machine is (lockstep, real time and an offline replay use it at the same
#: sample).
REBUILD_DELAY_S = 0.02


class BenchPlant:
    """PlantStepper whose stiffness (and thermal backlash) follows the running operating point.

    Parameters
    ----------
    model : gear_model.physics.model.GearPairModel
    sample_rate_hz : int
    input_torque_nm, pinion_speed_rpm : float
        Operating point the stiffness (and thermal backlash) is first built for.
    at_rest : bool
        Start at rest, flanks touching, no load (the bench); else in steady
        rolling at the operating point (a predictor joining a running bench).
    window_s : float
        Bench time over which the mean input torque and speed are taken.
    tolerance : float
        Relative change of either that rebuilds the stiffness (state kept). A
        rebuild the model refuses (``ParameterError``, e.g. the thermal backlash
        closing at the speed of a run-away plant) keeps the current stiffness and
        is counted in ``rebuild_failures`` (reason in ``last_rebuild_error``).
    speed_loop_bandwidth_hz : float
        Bandwidth of the speed loop that follows ``speed_reference_rad_s``
        (the bench's servo drive in speed mode; a predictor's virtual loop).
    initial_pinion_angle_rad : float
        theta1 of the steady-rolling start (``at_rest=False``) [rad].
    drive_loop : str
        Where the drive's loop closes with a compliant input shaft
        (:data:`gear_model.physics.dynamics.DRIVE_LOOPS`).
    drag_torque_nm : float
        Drag added to the load on the wheel [N m] (:data:`BEARING_DRAG_NM` for the bench's plant;
        0 for a predictor, whose load is the measured output torque, drag included).
    """

    def __init__(self, model, sample_rate_hz, input_torque_nm, pinion_speed_rpm, at_rest, window_s,
                 tolerance, speed_loop_bandwidth_hz=DEFAULT_SPEED_LOOP_BANDWIDTH_HZ,
                 initial_pinion_angle_rad=0.0, drive_loop='motor', drag_torque_nm=0.0):
        if not 0.0 <= drag_torque_nm <= 10.0:
            raise ParameterError('drag_torque_nm', drag_torque_nm, '0 .. 10 N m (bearing and seal drag)')
        self.drag_torque_nm = float(drag_torque_nm)
        self.stepper = PlantStepper(model, sample_rate_hz,
                                    input_torque_nm=max(abs(input_torque_nm), MIN_OPERATING_TORQUE_NM),
                                    pinion_speed_rpm=max(abs(pinion_speed_rpm), MIN_OPERATING_SPEED_RPM),
                                    speed_loop_bandwidth_hz=speed_loop_bandwidth_hz,
                                    initial_pinion_angle_rad=initial_pinion_angle_rad, drive_loop=drive_loop)
        if at_rest:
            rest = static_rolling_state(self.stepper.spec, 0.0, 0.0)
            self.stepper.set_state(dict(zip(STATE_KEYS, rest)))
        self.window_samples = max(1, int(round(window_s * sample_rate_hz)))
        self.tolerance = tolerance
        self._torque_sum = self._speed_sum = 0.0
        self._count = 0
        self.rebuilds = 0
        self.rebuild_failures = 0    # operating points the model could not build (stiffness kept)
        self.last_rebuild_error = ''
        self._samples = 0            # samples integrated so far
        self._delay_samples = int(round(REBUILD_DELAY_S * sample_rate_hz))
        self._pending = None         # (future of the spec, first sample it applies to)
        self._builder = None         # one thread, started at the first rebuild

    def restart(self, input_torque_nm, pinion_speed_rpm):
        """Steady rolling at a new operating point (a predictor joining a running bench)."""
        self._pending = None
        st = self.stepper
        st.set_operating_point(max(abs(input_torque_nm), MIN_OPERATING_TORQUE_NM),
                               max(abs(pinion_speed_rpm), MIN_OPERATING_SPEED_RPM))
        omega = abs(pinion_speed_rpm) * RPM_TO_RAD_S if abs(pinion_speed_rpm) >= MIN_OPERATING_SPEED_RPM else 0.0
        state = static_rolling_state(st.spec, omega, abs(input_torque_nm) if omega else 0.0)
        st.set_state(dict(zip(STATE_KEYS, state), speed_loop_on=False, time_s=0.0))

    def advance(self, n_samples, drive_torque_nm, load_torque_nm, speed_reference_rad_s=None):
        """``PlantStepper.advance`` (load clipped at 0, the drag added), then the operating-point update.

        A stiffness asked for by an update is used from the first call that starts
        ``REBUILD_DELAY_S`` or more after it (built in a thread meanwhile).
        """
        if self._pending is not None and self._samples >= self._pending[1]:
            self._apply_pending()
        data = self.stepper.advance(n_samples, drive_torque_nm, max(load_torque_nm, 0.0) + self.drag_torque_nm,
                                    speed_reference_rad_s=speed_reference_rad_s)
        self._torque_sum += float(np.sum(data[:, CHANNELS.index('input_torque[N*m]')]))
        self._speed_sum += float(np.sum(data[:, CHANNELS.index('pinion_speed[rad/s]')]))
        self._count += len(data)
        self._samples += len(data)
        if self._count >= self.window_samples:
            self._update_operating_point()
        return data

    def _update_operating_point(self):
        torque = max(abs(self._torque_sum / self._count), MIN_OPERATING_TORQUE_NM)
        rpm = max(abs(self._speed_sum / self._count) / RPM_TO_RAD_S, MIN_OPERATING_SPEED_RPM)
        self._torque_sum = self._speed_sum = 0.0
        self._count = 0
        st = self.stepper
        if self._pending is None and (abs(torque - st.input_torque_nm) > self.tolerance * st.input_torque_nm
                                      or abs(rpm - st.pinion_speed_rpm) > self.tolerance * st.pinion_speed_rpm):
            if self._builder is None:
                self._builder = ThreadPoolExecutor(max_workers=1, thread_name_prefix='stiffness')
            self._pending = (self._builder.submit(st.model.build_spec, torque, rpm),
                             self._samples + self._delay_samples)

    def _apply_pending(self):
        future, _ = self._pending
        self._pending = None
        try:
            spec = future.result()
        except ParameterError as exc:    # e.g. a run-away plant: no valid stiffness there
            self.rebuild_failures += 1
            self.last_rebuild_error = str(exc)
            return
        self.stepper.apply_spec(spec)
        self.rebuilds += 1

