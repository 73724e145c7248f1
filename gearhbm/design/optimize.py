"""Design optimization of the steady-state response: IPOPT on the harmonic-balance equations.

The problem (:class:`DesignProblem`): choose design variables d (see :mod:`gearhbm.design`) within
bounds to minimize a response objective over an operating band [Lambda_min, Lambda_max]:

* ``measure = "peak"``: max over the band of the response y (epigraph: min s s.t. y <= s);
* ``measure = "average"``: the mean of y over a uniform grid of the band.

The response y is ``p1_rms``, ``p2_rms``, ``max`` (both meshes: every p_l rms <= s) or
``weighted`` (w . p_rms), the paper's rms over ``rms_harmonics`` harmonics.

The NLP (:meth:`DesignProblem.build_nlp`), solved with ``casadi.nlpsol("ipopt")``, has as unknowns
d, s, the HB coefficients x_k at grid frequencies Lambda_k and, for every resonance peak, a
peak-tracking block (x_p, Lambda_p, mu_p): the maximum of y along the branch, by its KKT
conditions (an adjoint-bordered extended system, regular at folds, unlike the implicit-function
form grad y . (-J_x^-1 J_Lambda) = 0):

    r(x_p, P(d, Lambda_p)) = 0,   grad_x y(x_p) + J_x^T mu_p = 0,   mu_p . dr/dLambda = 0.

A fixed grid misses a sharp peak between two frequencies; the tracked peak does not. Every
residual and derivative comes from the same CasADi Function of the HB residual (x, P) with
P = P(d, Lambda), so IPOPT gets exact derivatives by AD.

The NLP only knows the solutions it is warm-started on: the max-response stable solution per
frequency from a continuation at the start design (the jump-up branch near resonances). Its
optimum is therefore verified (:func:`verify_design`): a full continuation with Floquet
stability and NI sweeps up and down. The verified objective is the max over the band of every
stable HB solution and of the NI responses; that, not the NLP's value, is what is reported.
"""
from __future__ import annotations

from gearhbm.design.objective import FORMULATIONS, HESSIANS, MEASURES, RESPONSES, NlpOptions, Objective
from gearhbm.design.problem import DesignProblem
from gearhbm.design.records import EvalCounter, NlpResult, WarmStart
from gearhbm.design.verify import Verification, response_rows, verify_design

__all__ = ["DesignProblem", "EvalCounter", "FORMULATIONS", "HESSIANS", "MEASURES", "NlpOptions", "NlpResult",
           "Objective", "RESPONSES", "Verification", "WarmStart", "response_rows", "verify_design"]
