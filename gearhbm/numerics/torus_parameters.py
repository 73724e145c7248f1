"""Continuation parameters of multi-frequency HB besides Lambda (at a fixed Lambda).

A torus branch can be followed in any of these, with the same exact Jacobian (the derivative of
the residual in the parameter by CasADi's AD of the same expression):

* ``damping_scale``: C -> p C (every damping entry scaled; 1 is the model);
* ``load_scale``: f -> p f (the mean force and its harmonics);
* ``kappa``: the first stiffness harmonic a_l1 of every mesh set to p (as the period-one alias);
* ``backlash`` (``b``): every mesh's half backlash b_l set to p;
* ``phase`` (``mesh_phase``, ``gamma``): the mesh phase Gamma of the second coordinate.

``excitation_at`` gives the numbers of the model at a parameter value (for the stability of a
branch point, the static guess and the NI), ``symbolic`` the CasADi pieces of the residual.
"""
from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from gearhbm.errors import ArgumentError

TORUS_PARAMETERS = ("Lambda", "damping_scale", "load_scale", "kappa", "backlash", "phase")
ALIASES = {"Omega": "Lambda", "b": "backlash", "mesh_phase": "phase", "gamma": "phase", "Gamma": "phase",
           "phase2": "phase"}


def canonical(name: str, excitation) -> str:
    """The parameter's name in TORUS_PARAMETERS (aliases resolved), checked against the model."""
    p = ALIASES.get(name, name)
    if p not in TORUS_PARAMETERS:
        raise ArgumentError("parameter", name, f"one of {', '.join(TORUS_PARAMETERS + tuple(ALIASES))}")
    ex = excitation
    if p == "kappa" and ex.stiffness_harmonics.shape[1] == 0:
        raise ArgumentError("parameter", name, "a parameter of the model (it has no stiffness harmonics)")
    if p == "phase" and (ex.n_coordinates < 2 or ex.base_of[1] is None):
        raise ArgumentError("parameter", name, "a parameter of the model (the second coordinate is not a mesh)")
    return p


def meshes(excitation) -> list:
    return [l for l, j in enumerate(excitation.base_of) if j is not None]


def value_of(name: str, excitation) -> float:
    """The parameter's value in the model (1 for the scale parameters)."""
    ex = excitation
    if name in ("damping_scale", "load_scale"):
        return 1.0
    if name == "kappa":
        return float(ex.stiffness_harmonics[meshes(ex)[0], 0, 0])
    if name == "backlash":
        return float(ex.b[meshes(ex)[0]])
    if name == "phase":
        return float(ex.phases[1])
    raise ArgumentError("parameter", name, "a parameter other than Lambda")


def excitation_at(excitation, name: str, value: float):
    """The TorusExcitation with the parameter set to `value` (numbers, as the residual uses them)."""
    ex, v = excitation, float(value)
    if name == "damping_scale":
        return dataclasses.replace(ex, C=v * ex.C)
    if name == "load_scale":
        return dataclasses.replace(ex, f=v * ex.f, force_harmonics=v * ex.force_harmonics)
    if name == "kappa":
        k = ex.stiffness_harmonics.copy()
        k[meshes(ex), 0, 0] = v
        return dataclasses.replace(ex, stiffness_harmonics=k)
    if name == "backlash":
        b = ex.b.copy()
        b[meshes(ex)] = v
        return dataclasses.replace(ex, b=b)
    if name == "phase":
        return dataclasses.replace(ex, phases=tuple(v if l == 1 else g for l, g in enumerate(ex.phases)))
    raise ArgumentError("parameter", name, "a parameter other than Lambda")


def symbolic(excitation, name: str, p, angles: np.ndarray, F: np.ndarray) -> tuple:
    """(C, F, kappa, b) of the residual as CasADi expressions in the parameter symbol `p`:
    C (L x L), F (nc x L), kappa (N x L) on the grid `angles` (N x d) and b (one per coordinate)."""
    ex = excitation
    C, Fx = ca.DM(ex.C), ca.DM(F)
    b = [float(v) for v in ex.b]
    if name == "damping_scale":
        C = p * C
    elif name == "load_scale":
        Fx = p * Fx
    elif name == "backlash":
        b = [p if j is not None else b[l] for l, j in enumerate(ex.base_of)]
    cols = []
    for l, j in enumerate(ex.base_of):
        if j is None:
            cols.append(ca.DM.ones(angles.shape[0], 1))
            continue
        th = ca.DM(angles[:, j]) + (p if (name == "phase" and l == 1) else ex.phases[l])
        k = 1
        for h, (a, s) in enumerate(ex.stiffness_harmonics[l], start=1):
            a = p if (name == "kappa" and h == 1) else float(a)
            k = k + a * ca.cos(h * th) + float(s) * ca.sin(h * th)
        cols.append(k if not isinstance(k, int) else ca.DM.ones(angles.shape[0], 1))
    return C, Fx, ca.horzcat(*cols), b
