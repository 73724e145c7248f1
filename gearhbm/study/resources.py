"""The resource rule of study files: every size-like key is bounded by a memory or work estimate.

A study is refused before anything is computed when one of its stages would need more than
``MEMORY_LIMIT`` bytes, or more than ``WORK_LIMIT`` elementary steps (Newton iterations, RK4 or
CVODES steps, sample evaluations) for one computed point or branch. The estimates are simple
formulas of the keys (measured on this code, rounded up); the message names the key, its valid
range and the estimate (``hbm.harmonics = 1000000 is not valid: expected an integer <= 645
(R = 1000000 needs ~3.5e+07 GB, the limit is 8 GB)``). The rule is documented in
``docs/study_file.md`` (section "Resource limits"); keep the two in step.
"""
from __future__ import annotations

import math

from gearhbm.errors import ConfigError

GB = 2 ** 30
MEMORY_LIMIT = 8 * GB           # bytes one stage may allocate (estimate)
WORK_LIMIT = 10 ** 9            # elementary steps of one point (or one branch, for continuation)
MAX_THREADS = 1024              # threads of the batched Floquet evaluation
RK4_REFINE = 64                 # the largest step refinement of Floquet at low Lambda (2**6)
MIN_STEP = 1e-12                # smallest continuation.ds_min
MAX_CHART_CELLS = 100_000       # Lambda cells of the [maps] stability chart
MAX_PERIODS = WORK_LIMIT // 1000  # periods integrated at one Lambda (~1000 CVODES steps each)
LAMBDA_FACTOR = 1000.0          # Lambda within [w_min / 1000, 1000 w_max] of the natural frequencies


def size_text(nbytes: float) -> str:
    """``~16 GB`` / ``~120 MB`` (the order of magnitude the estimate is good for)."""
    if nbytes >= 1e4 * GB:
        return f"~{nbytes / GB:.2g} GB"
    if nbytes >= GB:
        return f"~{nbytes / GB:.0f} GB"
    return f"~{max(nbytes / 2 ** 20, 1):.0f} MB"


def hbm_bytes(harmonics: int, time_points: int, dof: int) -> float:
    """Memory of one harmonic balance: the CasADi graph of the AFT residual and its Jacobian.

    Q (150 n + 4 n^2) bytes with n = L (2R + 1) unknowns (measured 1.2 GB at R = 100,
    Q = 2000, L = 2 and 180 MB at R = 3, Q = 80000).
    """
    n = dof * (2 * harmonics + 1)
    return float(time_points) * (150.0 * n + 4.0 * n * n)


def max_harmonics(dof: int = 1) -> int:
    """Largest R whose balance fits at its smallest Q = 2R + 1."""
    r = 1
    while hbm_bytes(2 * r, 4 * r + 1, dof) <= MEMORY_LIMIT:
        r *= 2
    lo, hi = r, 2 * r
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if hbm_bytes(mid, 2 * mid + 1, dof) <= MEMORY_LIMIT else (lo, mid)
    return lo


MAX_HARMONICS = max_harmonics(1)       # any model (one mesh); two meshes are checked with the model


def max_time_points(harmonics: int, dof: int = 1) -> int:
    n = dof * (2 * harmonics + 1)
    return int(MEMORY_LIMIT // (150.0 * n + 4.0 * n * n))


def memory_error(field: str, value, valid: str, nbytes: float, what: str) -> ConfigError:
    return ConfigError(field, value, f"{valid} ({what} needs {size_text(nbytes)}, the limit is "
                       f"{MEMORY_LIMIT / GB:.0f} GB)")


def work_error(field: str, value, valid: str, steps: float, what: str) -> ConfigError:
    return ConfigError(field, value, f"{valid} ({what} takes ~{steps:.2g} steps, the limit is "
                       f"{WORK_LIMIT:.0e})")


# --- key-level checks (before the model is known: one mesh, the smallest case) --------------------
def harmonics_key(name: str, r: int, limit: int = MAX_HARMONICS) -> int:
    if r > limit:
        raise memory_error(name, r, f"an integer 1..{limit}", hbm_bytes(r, 2 * r + 1, 1),
                           f"R = {r} at Q = 2R + 1")
    return r


def time_points_key(name: str, q: int, r: int) -> int:
    top = max_time_points(r, 1)
    if q > top:
        raise memory_error(name, q, f"an integer {2 * r + 1}..{top} at R = {r}", hbm_bytes(r, q, 1),
                           f"Q = {q}")
    return q


# --- checks of a whole study (the model known) ------------------------------------------------------
def check_hbm(prefix: str, harmonics: int, time_points: int, dof: int, field: str = "time_points") -> None:
    """One harmonic balance of the study (hbm, verification, a subharmonic level)."""
    need = hbm_bytes(harmonics, time_points, dof)
    if need > MEMORY_LIMIT:
        top = max_time_points(harmonics, dof)
        if top >= 2 * harmonics + 1:
            raise memory_error(f"{prefix}.{field}", time_points, f"an integer <= {top} at R = {harmonics} "
                               f"and {dof} meshes", need, f"R = {harmonics}, Q = {time_points}")
        raise memory_error(f"{prefix}.harmonics", harmonics, f"an integer <= {max_harmonics(dof)} with {dof} "
                           "meshes", need, f"R = {harmonics}, Q = {time_points}")


def check_continuation(opts: dict, n_unknowns: int) -> None:
    """Branch memory (points x unknowns) and Newton work (steps x iterations) of a continuation."""
    steps, newton = opts["max_steps"], opts["max_newton"]
    point_bytes = 8.0 * (4 * n_unknowns + 64)           # x, tangent, multipliers, record
    if steps * point_bytes > MEMORY_LIMIT:
        raise memory_error("continuation.max_steps", steps, f"an integer <= {int(MEMORY_LIMIT // point_bytes)}",
                           steps * point_bytes, f"a branch of {steps} points")
    if newton > 1000:
        raise work_error("continuation.max_newton", newton, "an integer 1..1000", float(newton) * steps,
                         f"{newton} iterations per point")
    if steps * newton > WORK_LIMIT:
        raise work_error("continuation.max_steps", steps, f"an integer <= {WORK_LIMIT // newton} with "
                         f"max_newton = {newton}", float(steps) * newton, f"{steps} steps x {newton} iterations")


def check_ds(opts: dict, span: float) -> None:
    """The arclength steps: ds_min above round-off, ds_max at most 10 ranges (a longer step jumps past it)."""
    top = max(span * 10.0, 1.0)
    if opts["ds_min"] < MIN_STEP:
        raise ConfigError("continuation.ds_min", opts["ds_min"], f"a number >= {MIN_STEP:g} (smaller steps add "
                          "nothing at double precision and let a stalled branch run without end)")
    if opts["ds_max"] > top:
        raise ConfigError("continuation.ds_max", opts["ds_max"], f"a number in (ds_min, {top:.3g}] "
                          "(10 times the parameter range, or 1)")


def check_stability(opts: dict, cycles: int) -> None:
    """RK4 steps of one monodromy matrix (steps per mesh cycle x cycles per period x refinement)."""
    work = float(opts["steps"]) * cycles * RK4_REFINE
    if work > WORK_LIMIT:
        top = max(4, WORK_LIMIT // (cycles * RK4_REFINE))
        raise work_error("stability.steps", opts["steps"], f"an integer 4..{top} at {cycles} mesh cycle(s) per "
                         "period", work, "one monodromy matrix")
    if opts["max_num_steps"] > WORK_LIMIT:
        raise work_error("stability.max_num_steps", opts["max_num_steps"], f"an integer 100..{WORK_LIMIT}",
                         float(opts["max_num_steps"]), "one cvodes period")
    if opts["threads"] > MAX_THREADS:
        raise ConfigError("stability.threads", opts["threads"], f"an integer 0..{MAX_THREADS} (0: one per core)")


def check_ni(opts: dict, dof: int) -> None:
    """The recorded window (memory) and the periods integrated at each Lambda (work)."""
    window = max(opts["record_periods"], opts["max_period"])
    samples = float(opts["samples_per_period"]) * window
    nbytes = samples * 2 * dof * 8 * 4              # states, copies for the period test and FFT
    if nbytes > MEMORY_LIMIT:
        per = 2 * dof * 8 * 4
        key = "samples_per_period" if opts["samples_per_period"] * 8 > window else "record_periods"
        other = window if key == "samples_per_period" else opts["samples_per_period"]
        raise memory_error(f"ni.{key}", opts[key], f"an integer <= {int(MEMORY_LIMIT // (per * other))}", nbytes,
                           f"a window of {window} periods x {opts['samples_per_period']} samples")
    periods = opts["transient_periods"] + window
    work = float(periods) * opts["samples_per_period"]
    if work > WORK_LIMIT:
        raise work_error("ni.transient_periods", opts["transient_periods"],
                         f"an integer <= {max(0, WORK_LIMIT // opts['samples_per_period'] - window)}", work,
                         f"{periods} periods x {opts['samples_per_period']} samples at each Lambda")
    if opts["max_steps"] > WORK_LIMIT:
        raise work_error("ni.max_steps", opts["max_steps"], f"an integer 100..{WORK_LIMIT}",
                         float(opts["max_steps"]), "one output interval")


def lambda_window(frequencies) -> tuple[float, float]:
    """The Lambda range a study may cover: 1/1000 of the lowest to 1000 times the highest mode."""
    return float(min(frequencies)) / LAMBDA_FACTOR, float(max(frequencies)) * LAMBDA_FACTOR


def check_lambda(field: str, value: float, window: tuple[float, float]) -> None:
    lo, hi = window
    if not (lo <= value <= hi) or not math.isfinite(value):
        raise ConfigError(field, value, f"a Lambda in [{lo:.3g}, {hi:.3g}] (1/1000 of the lowest to 1000 times "
                          "the highest natural frequency)")


# --- limits of library option keys (Key.limit: run before the library class checks the rest) ------
def max_newton_key(name: str, n: int, values: dict) -> None:
    if n > 1000:
        raise work_error(name, n, "an integer 1..1000", float(n) * values["max_steps"],
                         f"a branch of {values['max_steps']} points at {n} iterations")


def threads_key(name: str, n: int, values: dict) -> None:
    if n > MAX_THREADS:
        raise ConfigError(name, n, f"an integer 0..{MAX_THREADS} (0: one per core; each thread holds a workspace)")


def rk4_steps_key(name: str, n: int, values: dict) -> None:
    top = WORK_LIMIT // RK4_REFINE
    if n > top:
        raise work_error(name, n, f"an integer 4..{top}", float(n) * RK4_REFINE, "one monodromy matrix")


def step_limit_key(name: str, n: int, values: dict) -> None:
    if n > WORK_LIMIT:
        raise work_error(name, n, f"an integer 100..{WORK_LIMIT}", float(n), "one integration interval")


def ni_harmonics_key(name: str, h: int, values: dict) -> None:
    samples = values["samples_per_period"]
    if 2 * h + 1 > samples:
        raise ConfigError(name, h, f"an integer 1..{(samples - 1) // 2} (2 {name.split('.')[-1]} + 1 <= "
                          f"ni.samples_per_period = {samples})")


def int_range(lo: int, hi: int, what: str):
    """Key.limit of a count whose library class checks no range: lo..hi, with why it stops at hi."""
    def check(name: str, n: int, values: dict) -> None:
        if not lo <= n <= hi:
            raise ConfigError(name, n, f"an integer {lo}..{hi} ({what})")
    return check


# [nlp] of an optimization study: the NLP holds (grid_points + 2 max_peaks) harmonic balances.
NLP_LIMITS = {
    "grid_points": int_range(2, 1000, "each is a harmonic balance in the NLP"),
    "max_peaks": int_range(1, 64, "each tracked peak is a harmonic balance in the NLP"),
    "max_iter": int_range(1, 100000, "IPOPT iterations per NLP"),
    "max_outer": int_range(1, 1000, "trust-region NLPs per start"),
    "verify_rounds": int_range(1, 100, "each is a continuation over the band"),
    "print_level": int_range(0, 12, "IPOPT's levels"),
}
