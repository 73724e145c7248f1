"""How Floquet monodromy matrices are computed and judged (:class:`FloquetOptions`).

The options are validated here, with errors that name the field itself (``steps``, not
``stability.steps``); the study schema adds the section prefix.
"""
from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass

import numpy as np

from gearhbm.errors import ArgumentError
from gearhbm.validation import is_int

_log = logging.getLogger(__name__)

METHODS = ("rk4", "cvodes")
AUTO_SAMPLE_EPS = 0.01   # smoothing from which slope="auto" samples g' (see FloquetOptions)
THREADS_ENV = "GEARHBM_THREADS"   # threads = 0 means this many (set in case workers), else one per core


def env_threads() -> int:
    """GEARHBM_THREADS as a positive integer, or 0 (unset or not a positive integer: logged)."""
    v = os.environ.get(THREADS_ENV, "").strip()
    if not v:
        return 0
    if v.isdigit() and int(v) > 0:
        return int(v)
    _log.warning("ignoring %s=%r: expected a positive integer", THREADS_ENV, v)
    return 0


def _is_pos_float(v) -> bool:
    return isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) \
        and math.isfinite(float(v)) and float(v) > 0


@dataclass(frozen=True)
class FloquetOptions:
    """How the monodromy matrix is computed and judged.

    Attributes
    ----------
    method : "rk4" (fixed-step RK4, the fast default) or "cvodes" (adaptive reference).
    steps : RK4 steps per mesh cycle 2 pi / Lambda; the period T = 2 pi q m / Lambda is
        integrated in steps * q * m steps (q: denominator of the mesh ratio n = p/q, m: period
        multiple), so the resolution of the excitation is the same for every n and m.
    jit : allow compiling the RK4 function to machine code (gcc -O1, ``gearhbm.compiled``):
        ~5-10x faster calls (0.065 vs 0.7 ms at 512 steps) for a 0.6-1 s compile once per
        (shape, R, m, steps), stored in the persistent cache and loaded in 0.1 ms by later
        processes. Compiled only when it pays: a cached library is used at once, otherwise the
        function is interpreted until its calls have cost as much as a compile (see
        ``monodromy.Kernel``; same numbers either way). Falls back to the interpreted function
        (logged) if compilation fails. False: always interpreted.
    rtol, atol : cvodes tolerances.
    unstable_tol : a solution is unstable when max |mu| > 1 + unstable_tol. A threshold, not
        an accuracy: the default 1e-6 is below the RK4 error in |mu| (~1e-5), so only points
        within that distance of a bifurcation can be misjudged, and a larger value would bias
        where stability changes are located.
    liouville_tol : accuracy guard: ``FloquetResult.accurate`` is False when the relative
        Liouville error exceeds it.
    cvodes_method : "adams" (functional iteration, no Jacobian) or "bdf" (Newton).
    max_num_steps : cvodes step limit per period.
    slope : how RK4 samples g'(p) at its stages: "sample" (the derivative at the stage time),
        "average" (its mean over the stage's share of the step, which resolves where p crosses
        +-b inside a step) or "auto": average for the exact dead zone and for smoothing
        eps < AUTO_SAMPLE_EPS (0.01), sample otherwise. Measured (preset, R = 3, 512 steps,
        relative error of M): exact 5e-3 sample / 8e-6 average; eps = 1e-3: 1e-3 / 7e-6;
        eps = 0.01: 6e-6 / 1e-5; eps = 0.05: 1e-8 / 8e-6. Sampling is 4th order once the
        smoothing is resolved by the step, averaging is 2nd order but immune to the kinks.
    refine : double the RK4 steps (once per factor 2) while Lambda < 0.3 omega_max, so that the
        step resolves the fastest linear mode at low mesh frequency (see ``Floquet.level``).
    threads : threads of the batched evaluation (``Floquet.analyse_batch``, used for the points
        of a continuation branch); 0 = one per core, or the GEARHBM_THREADS environment variable
        (the workers of ``--jobs N`` get cores / N). The numbers do not depend on it.
    """

    method: str = "rk4"
    steps: int = 512
    jit: bool = True
    rtol: float = 1e-10
    atol: float = 1e-12
    unstable_tol: float = 1e-6
    liouville_tol: float = 1e-6
    cvodes_method: str = "adams"
    max_num_steps: int = 100000
    slope: str = "auto"
    refine: bool = True
    threads: int = 0

    def __post_init__(self):
        if self.method not in METHODS:
            raise ArgumentError("method", self.method, f"one of {list(METHODS)}")
        if not is_int(self.steps) or self.steps < 4:
            raise ArgumentError("steps", self.steps, "an integer >= 4 (RK4 steps per mesh cycle)")
        if not isinstance(self.jit, (bool, np.bool_)):
            raise ArgumentError("jit", self.jit, "true or false")
        for name in ("rtol", "atol", "unstable_tol", "liouville_tol"):
            v = getattr(self, name)
            if not _is_pos_float(v):
                raise ArgumentError(name, v, "a finite number > 0")
        if self.rtol >= 1e-2:
            raise ArgumentError("rtol", self.rtol, "a number in (0, 1e-2)")
        if self.cvodes_method not in ("adams", "bdf"):
            raise ArgumentError("cvodes_method", self.cvodes_method, "'adams' or 'bdf'")
        if not is_int(self.max_num_steps) or self.max_num_steps < 100:
            raise ArgumentError("max_num_steps", self.max_num_steps, "an integer >= 100")
        if not isinstance(self.refine, (bool, np.bool_)):
            raise ArgumentError("refine", self.refine, "true or false")
        if not is_int(self.threads) or self.threads < 0:
            raise ArgumentError("threads", self.threads, "an integer >= 0 (0: one per core)")
        if self.slope not in ("auto", "sample", "average"):
            raise ArgumentError("slope", self.slope, "'auto', 'sample' or 'average'")

    def resolved_slope(self, smoothing: float) -> str:
        """The RK4 slope rule used for a model with this smoothing ("sample" or "average")."""
        if self.slope != "auto":
            return self.slope
        return "sample" if smoothing >= AUTO_SAMPLE_EPS else "average"
