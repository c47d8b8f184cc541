"""The tooth-pair stiffness table used by the dynamics: build_mesh_stiffness().

Combines Eqs. (1)-(2) (temperature, POM modulus), (11)-(22) (potential
energy stiffness of one pair along the line of action), (5)-(10) and
(23)-(24) (off-line meshing ramps) and superposes the pairs in contact,
Eq. (13), tooth pair by tooth pair.

Convention (docs/design.md): theta1 = 0 when pair 0 reaches the theoretical
start of contact A; pair j reaches A at theta1 = j 2 pi / z1 and is in real
contact for pair angle phi = theta1 - start_offset_rad - j 2 pi / z1 in
[0, engagement_rad], with start_offset_rad = -(premature contact angle).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from types import MappingProxyType

import numpy as np

from gear_model.physics.geometry import GearGeometry
from gear_model.physics.materials import operating_temperature
from gear_model.physics.contact_extension import ramp_profile, real_contact_path
from gear_model.physics.parameters import ParameterError
from gear_model.physics.stiffness import pair_stiffness_n_m, pair_stiffness_terms_n_m

__all__ = ['MeshStiffness', 'build_mesh_stiffness', 'PAIR_GRID_POINTS']

PAIR_GRID_POINTS = 2001


def _read_only(array):
    array = np.array(array, float)
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class MeshStiffness:
    """Mesh stiffness of the pair at one operating point (immutable).

    Attributes
    ----------
    pair_angle_rad : ndarray (N,)
        Pinion angle from a pair's real start of contact, 0..engagement_rad.
    pair_stiffness_n_m : ndarray (N,)
        One tooth pair's stiffness along its engagement [N/m] (with linear
        ramps over PTC/ETC when off-line meshing is on).
    engagement_rad : float
        contact_ratio_real * 2 pi / z1.
    start_offset_rad : float
        Pinion angle of the real start of contact relative to A (<= 0).
    pitch_angle_rad : float
        2 pi / z1.
    contact_ratio_theoretical, contact_ratio_real : float
    mean_stiffness_n_m : float
        Mean of the total mesh stiffness over one mesh period.
    temperature_c : float
        Eq. (1) root temperature at this operating point [degC].
    material_temperature_c : float
        Temperature at which the moduli were taken (ambient without softening).
    pom_modulus_pa, pinion_modulus_pa : float
        Moduli used [Pa] (pom = the softer gear's).
    delta_s1_m, delta_s2_m : float
        Eq. (6) contact extensions (0 without off-line meshing).
    terms : mapping
        Per-term stiffnesses [N/m] on ``pair_angle_rad`` (hertz, bending1/2,
        shear1/2, axial1/2, body1/2; 1 = pinion, 2 = wheel), evaluated at the
        load point (A during PTC, B during ETC), without the ramp factor.
    input_torque_nm, pinion_speed_rpm : float
    temperature_softening, offline_meshing : bool
    """

    pair_angle_rad: np.ndarray
    pair_stiffness_n_m: np.ndarray
    engagement_rad: float
    start_offset_rad: float
    pitch_angle_rad: float
    contact_ratio_theoretical: float
    contact_ratio_real: float
    mean_stiffness_n_m: float
    temperature_c: float
    material_temperature_c: float
    pom_modulus_pa: float
    pinion_modulus_pa: float
    delta_s1_m: float
    delta_s2_m: float
    terms: MappingProxyType
    input_torque_nm: float
    pinion_speed_rpm: float
    temperature_softening: bool
    offline_meshing: bool

    def pair_stiffness_at(self, pair_angle_rad):
        """Stiffness of one pair at its pair angle (0 outside contact) [N/m]."""
        return np.interp(pair_angle_rad, self.pair_angle_rad, self.pair_stiffness_n_m,
                         left=0.0, right=0.0)

    def pairs_in_contact(self, theta1):
        """Indices j of the (up to two) pairs possibly in contact and their pair angles.

        Returns
        -------
        pair_index : ndarray (..., 2) of int
        pair_angle_rad : ndarray (..., 2)
        """
        theta = np.asarray(theta1, float)
        relative = theta - self.start_offset_rad
        newest = np.floor(relative / self.pitch_angle_rad).astype(np.int64)
        index = np.stack([newest, newest - 1], axis=-1)
        angle = relative[..., None] - index * self.pitch_angle_rad
        return index, angle

    def mesh_stiffness(self, theta1, pair_factors=None):
        """Total mesh stiffness k(theta1) [N/m], Eq. (13), vectorised.

        Parameters
        ----------
        theta1 : array_like
            Pinion angle [rad] (design.md convention).
        pair_factors : callable or array_like, optional
            Multiplicative factor per tooth pair j: ``pair_factors(j)`` with
            an integer array j, or a sequence F with factor ``F[j mod len(F)]``.
        """
        index, angle = self.pairs_in_contact(theta1)
        stiffness = self.pair_stiffness_at(angle)
        if pair_factors is not None:
            if callable(pair_factors):
                factors = np.asarray(pair_factors(index), float)
            else:
                table = np.asarray(pair_factors, float)
                factors = table[np.mod(index, table.size)]
            stiffness = stiffness * factors
        return stiffness.sum(axis=-1)


def build_mesh_stiffness(params, input_torque_nm, pinion_speed_rpm,
                         temperature_softening=True, offline_meshing=True):
    """Mesh stiffness table of the pair at one operating point.

    Parameters
    ----------
    params : GearPairParameters
    input_torque_nm : float
        Pinion shaft torque [N m] (>= 0).
    pinion_speed_rpm : float
        Pinion speed [rpm] (> 0, enters Eq. 1).
    temperature_softening : bool
        POM modulus at the Eq. (1) root temperature (True) or at ambient.
    offline_meshing : bool
        Premature/extended contact ramps, Eqs. (5)-(10), (23)-(24).

    Returns
    -------
    MeshStiffness
        Cached: equal inputs return the same immutable object.

    Raises
    ------
    ParameterError
        Bad operating point, root temperature above its limit, or a real
        contact ratio >= 2 (names ``input_torque_nm`` and the maximum torque).
    """
    for name, value in (('input_torque_nm', input_torque_nm),
                        ('pinion_speed_rpm', pinion_speed_rpm)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating,
                                                             np.integer)):
            raise ParameterError(name, value, 'must be a real number')
    return _build(params, float(input_torque_nm), float(pinion_speed_rpm),
                  bool(temperature_softening), bool(offline_meshing))


@lru_cache(maxsize=256)
def _build(params, input_torque_nm, pinion_speed_rpm, temperature_softening, offline_meshing):
    geometry = GearGeometry.from_parameters(params)
    temps = operating_temperature(params, input_torque_nm, pinion_speed_rpm,
                                  temperature_softening)
    theoretical = geometry.theoretical_engagement_rad
    if offline_meshing:
        path = real_contact_path(params, geometry, input_torque_nm, pinion_speed_rpm,
                                 temps.pinion_modulus_pa, temps.wheel_modulus_pa,
                                 temperature_softening)
        ptc, etc = path.ptc_pinion_angle_rad, path.etc_pinion_angle_rad
        delta_s1, delta_s2 = path.delta_s1_m, path.delta_s2_m
    else:
        ptc = etc = delta_s1 = delta_s2 = 0.0
    engagement = ptc + theoretical + etc
    pitch = geometry.pinion_pitch_angle_rad
    pair_angle = np.linspace(0.0, engagement, PAIR_GRID_POINTS)
    from_a, ramp = ramp_profile(pair_angle, ptc, theoretical, etc)
    distance_from_n1 = geometry.start_of_contact_m + geometry.rb1 * from_a
    terms = pair_stiffness_terms_n_m(geometry, params, temps.pinion_modulus_pa,
                                     temps.wheel_modulus_pa, distance_from_n1)
    pair_stiffness = ramp * pair_stiffness_n_m(terms)
    mean = np.trapezoid(pair_stiffness, pair_angle) / pitch
    return MeshStiffness(
        pair_angle_rad=_read_only(pair_angle),
        pair_stiffness_n_m=_read_only(pair_stiffness),
        engagement_rad=engagement, start_offset_rad=-ptc, pitch_angle_rad=pitch,
        contact_ratio_theoretical=geometry.contact_ratio,
        contact_ratio_real=engagement / pitch,
        mean_stiffness_n_m=float(mean), temperature_c=temps.root_temperature_c,
        material_temperature_c=temps.material_temperature_c,
        pom_modulus_pa=min(temps.wheel_modulus_pa, temps.pinion_modulus_pa),
        pinion_modulus_pa=temps.pinion_modulus_pa,
        delta_s1_m=delta_s1, delta_s2_m=delta_s2,
        terms=MappingProxyType({k: _read_only(v) for k, v in terms.items()}),
        input_torque_nm=input_torque_nm, pinion_speed_rpm=pinion_speed_rpm,
        temperature_softening=temperature_softening, offline_meshing=offline_meshing)
