"""What a design optimization minimizes (:class:`Objective`) and how the NLP is set up (:class:`NlpOptions`).

The response y is ``p1_rms``, ``p2_rms``, ``max`` (both meshes: every p_l rms <= s) or
``weighted`` (w . p_rms), the paper's rms over ``rms_harmonics`` harmonics; ``measure`` takes its
``peak`` (max over the band) or its ``average`` over the band.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gearhbm.errors import ConfigError

RESPONSES = ("p1_rms", "p2_rms", "max", "weighted")
MEASURES = ("peak", "average")
HESSIANS = ("exact", "limited-memory")
FORMULATIONS = ("grid", "peaks")


@dataclass(frozen=True)
class Objective:
    """What is minimized over the band [band[0], band[1]]."""

    band: tuple
    measure: str = "peak"
    response: str = "max"
    weights: tuple = (1.0, 1.0)
    rms_harmonics: int = 3
    limits: dict = field(default_factory=dict)   # {"p2_rms": 0.2}: peak limit of another response

    def __post_init__(self):
        lo, hi = self.band
        if not (0 < lo < hi and math.isfinite(hi)):
            raise ConfigError("objective.band", list(self.band), "[Lambda_min, Lambda_max] with 0 < min < max")
        if self.measure not in MEASURES:
            raise ConfigError("objective.measure", self.measure, f"one of {list(MEASURES)}")
        if self.response not in RESPONSES:
            raise ConfigError("objective.response", self.response, f"one of {list(RESPONSES)}")
        for k, v in self.limits.items():
            if k not in ("p1_rms", "p2_rms"):
                raise ConfigError(f"objective.limits.{k}", v, "a limit on p1_rms or p2_rms")
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0):
                raise ConfigError(f"objective.limits.{k}", v, "a number > 0 (peak rms limit)")

    def weight_rows(self, n_mesh: int) -> np.ndarray:
        """One row of mesh weights per response y_m; the objective is max_m y_m."""
        if self.response == "p1_rms":
            rows = [[1.0] + [0.0] * (n_mesh - 1)]
        elif self.response == "p2_rms":
            if n_mesh < 2:
                raise ConfigError("objective.response", self.response, "p1_rms for a one-mesh model")
            rows = [[0.0, 1.0]]
        elif self.response == "max":
            rows = np.eye(n_mesh).tolist()
        else:
            w = list(self.weights)[:n_mesh]
            if len(w) != n_mesh or any(x < 0 for x in w) or not any(w):
                raise ConfigError("objective.weights", list(self.weights), f"{n_mesh} weights >= 0, not all 0")
            rows = [w]
        return np.array(rows, dtype=float)

    def evaluate(self, rms: np.ndarray) -> np.ndarray:
        """Response y (max over the response rows) of rms values (..., L)."""
        rms = np.asarray(rms, dtype=float)
        return np.max(rms @ self.weight_rows(rms.shape[-1]).T, axis=-1)


@dataclass(frozen=True)
class NlpOptions:
    """Discretization of the band and IPOPT settings."""

    grid_points: int = 13          # fixed frequencies in the band (guards between the peaks)
    track_peaks: bool = True
    max_peaks: int = 4             # tracked peaks per response
    peak_window: float = 0.1       # a tracked peak stays within this distance of its start
    max_iter: int = 200
    tol: float = 1e-8
    hessian: str = "exact"
    print_level: int = 0
    smoothing: float = 0.005       # clearance smoothing eps of the NLP model (peak tracking needs
                                   # a continuous J_x); the verification uses the exact model
    trust_radius: float = 0.1      # first trust region, fraction of each design range
    x_radius: float = 2.0          # HB coefficients move at most trust_radius * x_radius
    max_outer: int = 8             # trust-region NLPs per start
    min_radius: float = 0.005
    max_radius: float = 1.0        # the trust region grows (x2 per accepted step) up to this
    formulation: str = "grid"      # "grid": HB at grid_points frequencies plus tracked peaks;
                                   # "peaks": tracked peaks only (plus the two band ends)
    peak_fraction: float = 0.5     # "peaks": track the peaks above this fraction of the largest
    warm_ds_max: float = 0.3       # "peaks": coarse warm-start continuation (step, Newton tol)
    warm_tol: float = 1e-7
    verify_rounds: int = 3         # "peaks": verifications (with model corrections between them)
    verify_tol: float = 0.003      # "peaks": accept when |verified - NLP| <= this * verified

    def __post_init__(self):
        if self.formulation not in FORMULATIONS:
            raise ConfigError("nlp.formulation", self.formulation, f"one of {list(FORMULATIONS)}")
        if not (isinstance(self.grid_points, int) and self.grid_points >= 2):
            raise ConfigError("nlp.grid_points", self.grid_points, "an integer >= 2")
        if self.hessian not in HESSIANS:
            raise ConfigError("nlp.hessian", self.hessian, f"one of {list(HESSIANS)}")
        if not (isinstance(self.smoothing, (int, float)) and self.smoothing >= 0):
            raise ConfigError("nlp.smoothing", self.smoothing, "a number >= 0")
        if not (0 < self.trust_radius <= 1):
            raise ConfigError("nlp.trust_radius", self.trust_radius, "a number in (0, 1]")
        if not (self.peak_window > 0):
            raise ConfigError("nlp.peak_window", self.peak_window, "a number > 0")
