"""A gear-train topology reduced to element coordinates, and to the dimensionless model.

Bodies (rigid parts) turn by angles theta, all in one global sense. Every elastic element l has
a deflection that is a length, z_l = A_l theta:

* mesh of gears a, b: z = r_a th_a + r_b th_b (external) or r_a th_a - r_b th_b (internal);
* flexible shaft segment from gear a to gear b: z = r_ref (th_a - th_b), r_ref the base radius of
  gear a, so that its torsional stiffness k_s [N m/rad] is k_s / r_ref^2 [N/m] on z (and its
  damping c_s / r_ref^2 [N s/m]).

With element forces F = k kappa(t) g(z) + c z' (g the dead zone of a mesh, g(z) = z for a shaft),
the bodies obey M theta'' = T - A^T F, hence (the paper's Eqs. 1-6, generalised)

    z'' + G F = A M^-1 T,        G = A M^-1 A^T.

In units of b_c and of the time 1/omega_c, omega_c = sqrt(k_1 G_11) (mesh 1, the paper's
omega_bar_11): W_ij = G_ij k_j / omega_c^2, C_ij = G_ij c_j / omega_c, f = A M^-1 T /
(omega_c^2 b_c), b = b / b_c. The sign of each mesh row is chosen so that its static mesh force
is positive (the "physical" convention). The dimensional scales are kept in
``ModelParams.meta["scales"]`` for engineering outputs (``gearhbm.results.engineering``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from gearhbm.errors import ArgumentError
from gearhbm.model import kinematics
from gearhbm.model.params import ModelParams
from gearhbm.model.topology import Topology


@dataclass(frozen=True)
class Reduction:
    """The dimensional reduction of a train: A (elements x bodies, rows signed), M, T, k, c.

    ``static_force`` solves A^T F = T (the static balance, teeth in contact); mesh entries are
    >= 0 by the choice of ``signs``. ``rigid_mode`` spans the nullspace of A (input body at 1).
    """

    topology: Topology
    A: np.ndarray
    signs: np.ndarray
    inertia: np.ndarray
    torque: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    backlash: np.ndarray
    static_force: np.ndarray
    rigid_mode: np.ndarray
    omega_c: float
    b_c: float
    mesh_ratios: tuple

    @property
    def G(self) -> np.ndarray:
        """A M^-1 A^T [1/kg]."""
        return (self.A / self.inertia[None, :]) @ self.A.T

    @property
    def elements(self) -> tuple:
        return tuple(e.kind for e in self.topology.elements)


def reduce(train, omega_c: float | None = None) -> Reduction:
    """The :class:`Reduction` of a :class:`~gearhbm.model.train.GearTrain`."""
    top = train.topology()
    n_el, n_b = len(top.elements), top.n_bodies
    gears = {g.name: g for g in train.gears}
    A = np.zeros((n_el, n_b))
    k, c, b = np.zeros(n_el), np.zeros(n_el), np.zeros(n_el)
    mesh_c = train.mesh_damping()
    for i, e in enumerate(top.elements):
        ra, rb = gears[e.gear_a].radius, gears[e.gear_b].radius
        if e.kind == "mesh":
            m = train.meshes[e.index]
            A[i, e.body_a] += ra
            A[i, e.body_b] += rb if m.kind == "external" else -rb
            k[i], c[i], b[i] = m.stiffness, mesh_c[e.index], m.backlash
        else:
            s = train.shafts[e.index]
            A[i, e.body_a], A[i, e.body_b] = ra, -ra
            k[i], c[i] = s.stiffness / ra**2, s.damping / ra**2
    M = np.array([sum(gears[g].inertia for g in body) for body in top.bodies])
    u = _rigid_mode(train, top, gears)
    T = np.zeros(n_b)
    i_in = top.body_of[train.input_gear]
    T[i_in] += train.input_torque
    shares = train.output_shares or (1.0 / len(train.output_gears),) * len(train.output_gears)
    for g, s in zip(train.output_gears, shares):
        j = top.body_of[g]
        T[j] += -s * train.input_torque * u[i_in] / u[j]   # takes the share s of the input power
    # A^T F = T: one equation per body, one of them redundant (the balanced rigid mode); the
    # others form a square, invertible system for a tree.
    keep = [j for j in range(n_b) if j != i_in]
    F = np.linalg.solve(A.T[keep], T[keep])
    signs = np.array([-1.0 if (e.kind == "mesh" and F[i] < 0) else 1.0 for i, e in enumerate(top.elements)])
    A, F = A * signs[:, None], F * signs
    G = (A / M[None, :]) @ A.T
    wc = math.sqrt(k[0] * G[0, 0]) if omega_c is None else float(omega_c)
    if not (math.isfinite(wc) and wc > 0):
        raise ArgumentError("model.omega_c", omega_c, "a frequency > 0 [rad/s]")
    return Reduction(top, A, signs, M, T, k, c, b, F, u, wc, float(train.characteristic_length),
                     kinematics.mesh_ratios(train, top))


def _rigid_mode(train, top: Topology, gears: dict) -> np.ndarray:
    """Body speeds of the rigid mode from the base radii (A u = 0 exactly, input body at 1)."""
    u = {top.body_of[train.input_gear]: 1.0}
    kinds = {i: m.kind for i, m in enumerate(train.meshes)}
    while len(u) < top.n_bodies:
        for e in top.elements:
            if (e.body_a in u) == (e.body_b in u):
                continue
            ra, rb = gears[e.gear_a].radius, gears[e.gear_b].radius
            if e.kind == "shaft":
                u[e.body_b if e.body_a in u else e.body_a] = u[e.body_a if e.body_a in u else e.body_b]
            elif e.body_a in u:
                u[e.body_b] = -u[e.body_a] * ra / rb * (1 if kinds[e.index] == "external" else -1)
            else:
                u[e.body_a] = -u[e.body_b] * rb / ra * (1 if kinds[e.index] == "external" else -1)
    return np.array([u[i] for i in range(top.n_bodies)])


def dimensionless(red: Reduction) -> tuple:
    """(W, C, f, b) of a reduced train: G k_j / omega_c^2, G c_j / omega_c, A M^-1 T /
    (omega_c^2 b_c), b / b_c."""
    wc, bc = red.omega_c, red.b_c
    G = red.G
    W = G * red.stiffness[None, :] / wc**2
    C = G * red.damping[None, :] / wc
    f = (red.A @ (red.torque / red.inertia)) / (wc**2 * bc)
    return W, C, f, red.backlash / bc


def model_params(train, red: Reduction) -> ModelParams:
    """The dimensionless ModelParams of a reduced train (see the module docstring)."""
    W, C, f, b = dimensionless(red)
    top = red.topology
    mesh_of = {i: train.meshes[e.index] for i, e in enumerate(top.elements) if e.kind == "mesh"}
    ks = [mesh_of[i].kappa_harmonics(f"train.meshes[{top.elements[i].index}]")
          if i in mesh_of else [] for i in range(len(top.elements))]
    ratios, phases = [], []
    it = iter(red.mesh_ratios)
    for i in range(len(top.elements)):
        ratios.append(next(it) if i in mesh_of else Fraction(1))
        phases.append(float(mesh_of[i].phase) if i in mesh_of else 0.0)
    common = dict(stiffness=W, damping=C, force=f, backlash=b, mesh_stiffness=ks,
                  label=train.label or "from a gear-train topology (physical convention)",
                  meta=scales(train, red))
    if len(top.elements) <= 2 and not top.shaft_elements:
        extra = dict(mesh_ratio=ratios[1], mesh_phase=phases[1]) if len(ratios) == 2 else {}
        return ModelParams(**common, **extra)
    return ModelParams(**common, mesh_ratios=tuple(ratios), mesh_phases=tuple(phases), elements=red.elements)


def scales(train, red: Reduction) -> dict:
    """Dimensional scales of the model (plain JSON data for ModelParams.meta)."""
    top = red.topology
    freq = kinematics.mesh_frequencies(train, top)     # teeth per radian of the input gear
    meshes = top.mesh_elements
    rpm_per_lambda = red.omega_c / float(freq[0]) * 60.0 / (2 * math.pi)
    outputs = {g: float(red.torque[top.body_of[g]]) for g in train.output_gears}
    return {
        "convention": "physical",
        "omega_c": red.omega_c,
        "b_c": red.b_c,
        "output_torque": outputs,
        "scales": {
            "omega_c": red.omega_c,
            "b_c": red.b_c,
            "elements": list(red.elements),
            "names": [f"{e.gear_a}-{e.gear_b}" for e in top.elements],
            "stiffness": red.stiffness.tolist(),
            "damping": red.damping.tolist(),
            "static_force": red.static_force.tolist(),
            "mesh_ratios": [str(n) for n in red.mesh_ratios],
            "input_gear": train.input_gear,
            "input_torque": float(train.input_torque),
            "input_rpm_per_lambda": rpm_per_lambda,
            "mesh_frequency_hz_per_lambda": [float(n) * red.omega_c / (2 * math.pi) for n in red.mesh_ratios],
            "mesh_coordinates": list(meshes),
        },
    }
