"""Design optimization of the steady-state response: IPOPT on the harmonic-balance equations.

One import for the pieces: the objective and NLP options (:mod:`gearhbm.design.objective`), the NLP
itself (:class:`~gearhbm.design.problem.DesignProblem`, whose docstring states the problem and its
peak-tracking formulation), its records (:mod:`gearhbm.design.records`) and the verification of
an optimum by continuation, Floquet and NI (:func:`~gearhbm.design.verify.verify_design`).
"""
from __future__ import annotations

from gearhbm.design.objective import FORMULATIONS, HESSIANS, MEASURES, RESPONSES, NlpOptions, Objective
from gearhbm.design.problem import DesignProblem
from gearhbm.design.records import EvalCounter, NlpResult, WarmStart
from gearhbm.design.verify import Verification, response_rows, verify_design

__all__ = ["DesignProblem", "EvalCounter", "FORMULATIONS", "HESSIANS", "MEASURES", "NlpOptions", "NlpResult",
           "Objective", "RESPONSES", "Verification", "WarmStart", "response_rows", "verify_design"]
