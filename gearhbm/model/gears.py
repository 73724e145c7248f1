"""Dimensional gear data (Table 1 of the paper) and its reduction to the dimensionless Eq. 6.

Coordinates follow Eq. 3: p1 = r1 th1 + r2 th2 + e1, p2 = r3 th2 + r4 th4 + e2. Eliminating the
rotations from Eq. 1 gives Eq. 4 with positive couplings r2 r3 / I23. The output torque follows
from the static torque balance, T4 = -T1 r2 r4 / (r1 r3): a loaded train has f2 < 0 in these
coordinates.

Two sign conventions are offered (see README, "Sign conventions"):

* ``"paper"``: Eq. 6 exactly as printed, positive couplings and f2 = +|f2|. This is what
  reproduces the paper's figures.
* ``"physical"``: the consistent derivation with p2 flipped (p2 -> -p2), so that both mean mesh
  forces are positive; the couplings W12, W21, C12, C21 become negative.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gearhbm.errors import ConfigError
from gearhbm.model.params import ModelParams, checked_vector, as_fraction

CONVENTIONS = ("paper", "physical")


@dataclass(frozen=True)
class GearData:
    """Dimensional data of the two-mesh train, SI units.

    base_radius : r1..r4 [m]; inertia : I1..I4 [kg m^2]; mesh_stiffness : mean k1m, k2m [N/m];
    mesh_damping : c1, c2 [N s/m] (or give damping_ratio, the paper's zeta = c / (2 sqrt(k m_pair)));
    torque : input torque T1 [N m]; characteristic_length : b_c [m];
    backlash : half backlash of each mesh [m]; stiffness harmonics and mesh ratio as in ModelParams.
    """

    base_radius: tuple
    inertia: tuple
    mesh_stiffness: tuple
    torque: float
    characteristic_length: float
    backlash: tuple
    mesh_damping: tuple | None = None
    damping_ratio: float | tuple | None = None
    mesh1_stiffness: list = field(default_factory=list)
    mesh2_stiffness: list = field(default_factory=list)
    mesh_ratio: object = 1
    mesh_phase: float = 0.0

    def __post_init__(self):
        checked_vector("gears.base_radius", self.base_radius, 4, positive=True)
        checked_vector("gears.inertia", self.inertia, 4, positive=True)
        checked_vector("gears.mesh_stiffness", self.mesh_stiffness, 2, positive=True)
        checked_vector("gears.backlash", self.backlash, 2, positive=True)
        checked_vector("gears.torque", [self.torque], 1)
        checked_vector("gears.characteristic_length", [self.characteristic_length], 1, positive=True)
        if (self.mesh_damping is None) == (self.damping_ratio is None):
            raise ConfigError("gears.mesh_damping", self.mesh_damping,
                              "exactly one of mesh_damping [N s/m] or damping_ratio")
        if self.mesh_damping is not None:
            checked_vector("gears.mesh_damping", self.mesh_damping, 2, nonnegative=True)
        else:
            z = np.broadcast_to(np.asarray(self.damping_ratio, dtype=float), (2,))
            checked_vector("gears.damping_ratio", z, 2, nonnegative=True)
        as_fraction("gears.mesh_ratio", self.mesh_ratio)

    # --- derived dimensional quantities --------------------------------------------------------
    def pair_masses(self):
        """Equivalent masses of the isolated pairs, m12 and m34 (paper, section 4.1)."""
        r1, r2, r3, r4 = self.base_radius
        I1, I2, I3, I4 = self.inertia
        return I1 * I2 / (r1**2 * I2 + r2**2 * I1), I3 * I4 / (r3**2 * I4 + r4**2 * I3)

    def damping_coefficients(self) -> np.ndarray:
        if self.mesh_damping is not None:
            return np.asarray(self.mesh_damping, dtype=float)
        z = np.broadcast_to(np.asarray(self.damping_ratio, dtype=float), (2,))
        m = np.array(self.pair_masses())
        return 2 * z * np.sqrt(np.asarray(self.mesh_stiffness, dtype=float) * m)

    def equivalent_masses(self):
        """m1, m2, m3 of Eq. 5."""
        r1, r2, r3, r4 = self.base_radius
        I1, I2, I3, I4 = self.inertia
        I23 = I2 + I3
        m1 = I1 * I23 / (r1**2 * I23 + I1 * r2**2)
        m2 = I23 / (r2 * r3)
        m3 = I4 * I23 / (r4**2 * I23 + I4 * r3**2)
        return m1, m2, m3

    def output_torque(self) -> float:
        """T4 from the static torque balance of the rigid train."""
        r1, r2, r3, r4 = self.base_radius
        return -self.torque * r2 * r4 / (r1 * r3)

    def characteristic_frequency(self) -> float:
        """omega_c = omega_bar_11 = sqrt(k1m / m1) [rad/s]."""
        m1, _, _ = self.equivalent_masses()
        return float(np.sqrt(self.mesh_stiffness[0] / m1))

    def to_model(self, convention: str = "paper", omega_c: float | None = None) -> ModelParams:
        """Dimensionless Eq. 6 coefficients (Eq. 5, 6c)."""
        if convention not in CONVENTIONS:
            raise ConfigError("model.convention", convention, f"one of {CONVENTIONS}")
        wc = self.characteristic_frequency() if omega_c is None else float(omega_c)
        if not (np.isfinite(wc) and wc > 0):
            raise ConfigError("model.omega_c", omega_c, "a frequency > 0 [rad/s]")
        r1, r2, r3, r4 = self.base_radius
        I1, I2, I3, I4 = self.inertia
        k1, k2 = self.mesh_stiffness
        c1, c2 = self.damping_coefficients()
        m1, m2, m3 = self.equivalent_masses()
        bc = self.characteristic_length
        W = np.array([[k1 / m1, k2 / m2], [k1 / m2, k2 / m3]]) / wc**2
        C = np.array([[c1 / m1, c2 / m2], [c1 / m2, c2 / m3]]) / wc
        f1 = r1 * self.torque / (I1 * wc**2 * bc)
        f2 = r4 * self.output_torque() / (I4 * wc**2 * bc)
        if convention == "paper":
            # Eq. 6 as printed: positive couplings and f2 = +|f2| (= about 4 f1 for Table 1).
            f = np.array([f1, abs(f2)])
        else:
            # p2 -> -p2: the dead zone is odd, so the couplings change sign and f2 > 0.
            flip = np.array([[1.0, -1.0], [-1.0, 1.0]])
            W, C, f = W * flip, C * flip, np.array([f1, -f2])
        b = np.asarray(self.backlash, dtype=float) / bc
        return ModelParams(
            stiffness=W, damping=C, force=f, backlash=b,
            mesh_stiffness=[self.mesh1_stiffness, self.mesh2_stiffness],
            mesh_ratio=self.mesh_ratio, mesh_phase=self.mesh_phase,
            label=f"from gear data ({convention} convention)",
            meta={"convention": convention, "omega_c": wc, "b_c": bc,
                  "output_torque": self.output_torque()},
        )
