"""Engineering outputs of a dimensionless solution: rpm, Hz, newtons and micrometres.

A model reduced from a gear-train topology (``gearhbm.model.reduction``) keeps its dimensional
scales in ``ModelParams.meta["scales"]``: omega_c [rad/s], b_c [m], and per element its
stiffness k_l [N/m], damping c_l [N s/m] and static force [N]. With them a solution p(t) in
units of b_c and of the time 1/omega_c gives, per element l,

    dynamic mesh force    F_l(t) = k_l kappa_l(t) b_c g(p_l; b_l) + c_l b_c omega_c p_l'(t)   [N]
    dynamic factor        max_t F_l(t) / F_l,static
    DTE amplitude         b_c (max_t p_l - min_t p_l) / 2                                    [um]

(for a flexible shaft segment g(p) = p and kappa = 1: its F_l is the twist force on r_ref).
Lambda is the mesh-1 frequency over omega_c, so the input speed is Lambda times
``input_rpm_per_lambda`` and mesh l runs at Lambda times ``mesh_frequency_hz_per_lambda[l]``.
Everything here is plain NumPy on samples; nothing is solved.
"""
from __future__ import annotations

from fractions import Fraction

import numpy as np

from gearhbm import fourier
from gearhbm.errors import ArgumentError


def scales(params) -> dict:
    """The dimensional scales of a model (ArgumentError if it has none: not from a topology)."""
    s = (params.meta or {}).get("scales")
    if not s:
        raise ArgumentError("params.meta", sorted(params.meta or {}),
                            "a model reduced from a gear-train topology (GearTrain.to_model), which keeps "
                            "its dimensional scales")
    return s


def has_scales(params) -> bool:
    """Whether a model carries the dimensional scales of its gear train."""
    return bool((params.meta or {}).get("scales"))


def dimensional_axis(params):
    """(label, units per unit Lambda) of the figures' second x axis, or None without gear data.

    A model from a gear-train topology has tooth counts: the input speed in rpm. A model from
    dimensional gear data without tooth counts (the paper's Table 1, ``[gears]``) has omega_c:
    the mesh frequency in Hz, Lambda omega_c / (2 pi).
    """
    meta = params.meta or {}
    if has_scales(params):
        return "input speed [rpm]", float(scales(params)["input_rpm_per_lambda"])
    if meta.get("omega_c"):
        return "mesh frequency [Hz]", float(meta["omega_c"]) / (2 * np.pi)
    return None


def input_speed_rpm(Lambda, params):
    """Input shaft speed [rpm] at dimensionless mesh frequency Lambda."""
    return np.asarray(Lambda, dtype=float) * scales(params)["input_rpm_per_lambda"]


def mesh_frequencies_hz(Lambda, params) -> np.ndarray:
    """Mesh frequency of every mesh [Hz] at Lambda (last axis: the meshes)."""
    per = np.asarray(scales(params)["mesh_frequency_hz_per_lambda"], dtype=float)
    return np.asarray(Lambda, dtype=float)[..., None] * per


def coordinate_ratios(params) -> tuple:
    """(n_l, Gamma_l) per coordinate."""
    return tuple(Fraction(r) for r in params.mesh_ratios), tuple(float(g) for g in params.mesh_phases)


def element_kinds(params) -> tuple:
    """"mesh" or "shaft" per coordinate."""
    return tuple(params.elements)


def stiffness_samples(params, Lambda: float, t) -> np.ndarray:
    """kappa_l(t) of every coordinate at the dimensionless times t, shape (L, len(t))."""
    t = np.asarray(t, dtype=float)
    ratios, phases = coordinate_ratios(params)
    out = np.ones((params.n_mesh, t.size))
    for l in range(params.n_mesh):
        arg = float(ratios[l]) * Lambda * t + phases[l]
        for h, (a, b) in enumerate(params.mesh_stiffness[l], start=1):
            out[l] += a * np.cos(h * arg) + b * np.sin(h * arg)
    return out


def samples(coefficients, Lambda: float, divisor: int = 1, Q: int = 256):
    """(t, p, p') on one period from harmonic-balance coefficients.

    Parameters
    ----------
    coefficients : (L, 2R+1) array
        [a0, a1, b1, ...] of each coordinate on the fundamental Lambda / divisor.
    Lambda : float
        Mesh-1 frequency (dimensionless).
    divisor : int
        The fundamental is Lambda / divisor (the common denominator of the mesh ratios, times
        the period multiple of a subharmonic).
    Q : int
        Samples per period.
    """
    c = np.atleast_2d(np.asarray(coefficients, dtype=float))
    R = (c.shape[1] - 1) // 2
    w0 = Lambda / divisor
    E = fourier.synthesis_matrix(R, Q)
    D = fourier.derivative_matrix(R)
    t = fourier.sample_angles(Q) / w0
    return t, c @ E.T, (c @ D.T) @ E.T * w0


def dynamic_force(p, dp, t, Lambda: float, params) -> np.ndarray:
    """F_l(t) [N] of every element (rows), from samples p and p' = dp/dt at times t."""
    s = scales(params)
    p, dp = np.atleast_2d(p), np.atleast_2d(dp)
    k = np.asarray(s["stiffness"], dtype=float)[:, None]
    c = np.asarray(s["damping"], dtype=float)[:, None]
    bc, wc = s["b_c"], s["omega_c"]
    b = np.asarray(params.backlash, dtype=float)[:, None]
    g = np.maximum(p - b, 0.0) + np.minimum(p + b, 0.0)
    kinds = element_kinds(params)
    shaft = np.array([kind == "shaft" for kind in kinds])[:, None]
    g = np.where(shaft, p, g)
    kappa = np.where(shaft, 1.0, stiffness_samples(params, Lambda, t))
    return k * kappa * bc * g + c * bc * wc * dp


def dynamic_factor(force, params) -> np.ndarray:
    """Peak dynamic force over static force, per element (NaN where the static force is 0)."""
    static = np.asarray(scales(params)["static_force"], dtype=float)
    peak = np.max(np.atleast_2d(force), axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(static != 0, peak / np.where(static != 0, static, 1.0), np.nan)


def dte_amplitude_um(p, params) -> np.ndarray:
    """Half peak-to-peak of the element deflection b_c p_l [um] (the dynamic transmission error)."""
    p = np.atleast_2d(p)
    return 0.5 * (np.max(p, axis=-1) - np.min(p, axis=-1)) * scales(params)["b_c"] * 1e6


def engineering_row(coefficients, Lambda: float, params, divisor: int = 1, Q: int = 256) -> dict:
    """The engineering columns of one solution: input_rpm, then per mesh l = 1..L
    ``f_mesh{l}_Hz``, ``F{l}_peak_N``, ``dynamic_factor{l}``, ``dte{l}_um``."""
    t, p, dp = samples(coefficients, Lambda, divisor, Q)
    F = dynamic_force(p, dp, t, Lambda, params)
    factor, dte = dynamic_factor(F, params), dte_amplitude_um(p, params)
    hz = mesh_frequencies_hz(Lambda, params)
    row = {"input_rpm": float(input_speed_rpm(Lambda, params))}
    meshes = [i for i, kind in enumerate(element_kinds(params)) if kind == "mesh"]
    for m, i in enumerate(meshes, start=1):
        row[f"f_mesh{m}_Hz"] = float(hz[m - 1])
        row[f"F{m}_peak_N"] = float(np.max(F[i]))
        row[f"dynamic_factor{m}"] = float(factor[i])
        row[f"dte{m}_um"] = float(dte[i])
    return row


def branch_columns(branch, params, Q: int = 256) -> dict:
    """The :func:`engineering_row` columns of every point of a Lambda branch, as arrays.

    ``params`` is the model the branch was computed with (its scales and stiffness harmonics);
    only a continuation in Lambda has one model for every point, so other parameters are refused.
    """
    if branch.parameter not in ("Lambda", "Omega"):
        raise ArgumentError("branch.parameter", branch.parameter, "Lambda (the model changes along a "
                            "continuation in another parameter)")
    divisor = int(branch.ratio_den) * int(branch.period_multiple)
    rows = [engineering_row(c, float(lam), params, divisor, Q)
            for c, lam in zip(branch.coefficients(), branch.param)]
    if not rows:
        return {}
    return {k: np.array([r[k] for r in rows]) for k in rows[0]}
