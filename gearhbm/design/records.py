"""What one design optimization run keeps: evaluation counts, warm starts, NLP results."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class EvalCounter:
    """Counts HB residual and Jacobian evaluations of one HarmonicBalance instance.

    Reads the instance's own counters (every residual and Jacobian evaluation, including the
    fused corrector steps of continuation, increments them), so the same count covers
    continuation, Newton solves and our own calls; evaluations made through other Functions (the
    peak systems) are added to ``extra_residual`` / ``extra_jacobian``.
    """

    def __init__(self, hb):
        self.hb = hb
        self._r0, self._j0 = hb.stats.residual, hb.stats.jacobian
        self.extra_residual = self.extra_jacobian = 0
        self.nlp_residual = self.nlp_jacobian = 0

    @property
    def residual(self) -> int:
        return self.hb.stats.residual - self._r0 + self.extra_residual

    @property
    def jacobian(self) -> int:
        return self.hb.stats.jacobian - self._j0 + self.extra_jacobian

    @property
    def total(self) -> int:
        return self.residual + self.jacobian + self.nlp_residual + self.nlp_jacobian

    def snapshot(self) -> dict:
        return {"hb_residual": self.residual, "hb_jacobian": self.jacobian,
                "nlp_residual": self.nlp_residual, "nlp_jacobian": self.nlp_jacobian,
                "total": self.total}


@dataclass
class WarmStart:
    """Start of the NLP: grid solutions and peaks on the max-response stable branch."""

    d: np.ndarray
    Lambdas: np.ndarray
    X: np.ndarray                    # (N, n) coefficients at the grid frequencies
    peaks: list                      # [(row, x, Lambda, mu)]
    branch: object = None
    dropped: list = field(default_factory=list)   # grid frequencies without a stable solution
    bias: list = field(default_factory=list)      # per peak: stable max near it - peak value (<= 0)


@dataclass
class NlpResult:
    d: np.ndarray
    objective: float
    status: str
    success: bool
    iterations: int
    wall_time: float
    grid: np.ndarray
    X: np.ndarray
    peaks: list
    stats: dict = field(default_factory=dict)
