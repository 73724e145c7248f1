"""The starting guess of a branch from numerical integration (``start_from = "ni"``).

From the static equilibrium, Newton at the first Lambda finds the solution nearest the linear
limit; on an overhang of a softening resonance that may be a branch no test rig meets (and one
that ends at the nearest fold). Integrating the equations from rest to a steady state at the
first Lambda gives the motion a rig does settle on; its Fourier coefficients, in the HB basis,
are the guess that Newton polishes into the branch's first point.
"""
from __future__ import annotations

import numpy as np

from gearhbm.errors import ArgumentError, ContinuationError
from gearhbm.numerics.integrate import IntegrationOptions, steady_state
from gearhbm.numerics.subharmonic import coefficients_from_steady_state


def ni_guess(hb, P, options: IntegrationOptions | None = None) -> tuple[np.ndarray, dict]:
    """HB coefficients of the NI steady state at the parameter vector P, and what NI found.

    Parameters
    ----------
    hb : HarmonicBalance
        The basis of the guess (R harmonics of Lambda / (q m)).
    P : array_like
        The parameter vector of the branch's first point. NI integrates the model's own
        parameters at Lambda = P[0], so P must be the model's parameter vector at that Lambda
        (a continuation in the mesh frequency).
    options : IntegrationOptions, optional
        Settings of the integration from the static deflection at rest (default:
        ``IntegrationOptions()``: 300 transient periods; with ``settle_tol > 0`` the transient
        stops once the Poincare map has settled).

    Returns
    -------
    x0 : ndarray (n_mesh * (2R + 1),)
        The guess.
    info : dict
        ``ni_period`` (the period NI found, in excitation periods), ``ni_rms`` (its p_rms
        per mesh, NI's definition) and ``ni_transient_periods`` (the periods it integrated
        before sampling the map).

    Raises
    ------
    ArgumentError
        P is not the model's parameter vector at P[0].
    ContinuationError
        NI found no periodic motion, or one whose period the HB basis cannot hold (NI settled on
        a period-2 motion where the branch is period-1).
    """
    model = hb.model
    P = np.asarray(P, dtype=float)
    Lambda = float(P[0])
    if not np.allclose(P, model.P(Lambda), rtol=1e-14, atol=0.0):
        raise ArgumentError("start_from", "ni", '"static" unless the continuation parameter is the mesh '
                            "frequency (NI integrates the model's own parameters)")
    ss = steady_state(model, Lambda, options=options)
    try:
        x0 = coefficients_from_steady_state(ss, hb.n_mesh, hb.R, hb.m)
    except ArgumentError as err:
        raise ContinuationError(f'start_from = "ni": {err.valid}; the HB branch is period-{hb.m}, '
                                "so it cannot start from that motion (start elsewhere, or from "
                                '"static")') from None
    return x0, {"ni_period": int(ss["period"]), "ni_rms": [float(r) for r in ss["rms"]],
                "ni_transient_periods": int(ss["transient_periods"])}
