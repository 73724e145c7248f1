"""The NI integrator's CVODES run without CasADi's per-callback overhead, bit for bit the same.

Profile of one fig02 NI point (CVODES Adams through ``casadi.integrator``, ~60,000 steps,
~90,000 right-hand sides and ~19,000 Jacobians in 332 periods): about a third of the time is
the two ``clock()`` calls CasADi's timing statistics make around every callback (a system call
each for the process CPU clock), a third the rest of its callback wrapper and the virtual
machine of the SX right-hand side, and only about a quarter CVODES itself. This module
compiles a small C driver (:mod:`~gearhbm.numerics.cvodes_driver_c`) together with CasADi's generated code of the
integrator's own ``daeF`` and ``jacF`` and links it to the CVODES inside CasADi's plugin, so
the same CVODES makes the same calls on the same numbers: the states match the CasADi
integrator's to the last bit (checked at the first use of every library and options in each
process, and in the tests), at 3-4x less time.

When it is used (:func:`runner`): on Linux with a C compiler, unless ``GEARHBM_COMPILE=never``.
A library already in the compiled cache (:mod:`gearhbm.compiled`) is used at once; otherwise the
CasADi integrator runs and its time is charged until it reaches the expected compile time
(the rent-or-buy rule of the Floquet kernel, ``GEARHBM_COMPILE=eager`` compiles at once). Any
failure (no compiler, an unrecognised CVODES memory layout, a self-check that differs) logs
once and leaves the CasADi integrator in place.
"""
from __future__ import annotations

import atexit
import ctypes
import hashlib
import logging
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

from gearhbm import caches, compiled
from gearhbm.numerics.cvodes_driver_c import DRIVER_C
from gearhbm.numerics.monodromy import compile_policy

__all__ = ["NAME", "DEFAULT_COMPILE_SECONDS", "DirectRunner", "DirectFailure", "run", "runner", "charge",
           "self_check", "flag_name", "clear", "state", "charged_seconds", "expected_compile_seconds"]

_log = logging.getLogger(__name__)

NAME = "gear_ni_cvodes"
DEFAULT_COMPILE_SECONDS = 0.6     # measured 0.3 s quiet; a compile under load takes longer
_CASADI_DIR = Path(ca.__file__).resolve().parent
_LINK = ("-L" + str(_CASADI_DIR), "-l:libcasadi_integrator_cvodes.so", "-l:libcasadi_sundials_common.so",
         "-Wl,-rpath," + str(_CASADI_DIR))
_FLAGS = {-1: "CV_TOO_MUCH_WORK", -2: "CV_TOO_MUCH_ACC", -3: "CV_ERR_FAILURE", -4: "CV_CONV_FAILURE",
          -5: "CV_LINIT_FAIL", -6: "CV_LSETUP_FAIL", -7: "CV_LSOLVE_FAIL", -8: "CV_RHSFUNC_FAIL",
          -9: "CV_FIRST_RHSFUNC_ERR", -10: "CV_REPTD_RHSFUNC_ERR", -11: "CV_UNREC_RHSFUNC_ERR",
          -12: "CV_RTFUNC_FAIL", -20: "CV_MEM_FAIL", -21: "CV_MEM_NULL", -22: "CV_ILL_INPUT",
          -23: "CV_NO_MALLOC", -24: "CV_BAD_K", -25: "CV_BAD_T", -26: "CV_BAD_DKY",
          -27: "CV_TOO_CLOSE", -100: "layout not probed", -101: "out of memory"}
_LMM = {"adams": 1, "bdf": 2}


def flag_name(flag: int) -> str:
    """CVODES's name of a return flag (as CasADi reports it)."""
    return _FLAGS.get(int(flag), f"flag {int(flag)}")


class DirectFailure(RuntimeError):
    """CVODES returned an error flag; ``str()`` is CasADi's wording of it."""

    def __init__(self, flag: int):
        self.flag = int(flag)
        super().__init__(f'CVode returned "{flag_name(flag)}". Consult CVODES documentation')


def _pointer(a: np.ndarray, kind):
    return a.ctypes.data_as(ctypes.POINTER(kind))


def _sources(integrator: ca.Function) -> dict:
    """The driver's C sources for ``integrator``'s daeF and jacF, their cache structure, sizes
    and the sparsity patterns the driver is given."""
    dae, jac = integrator.get_function("daeF"), integrator.get_function("jacF")
    nx = dae.sparsity_in(1).nnz()
    sp_j = jac.sparsity_out(0)
    sp_m = sp_j + ca.Sparsity.diag(nx)            # CasADi's linear-solver pattern
    A, b = ca.MX.sym("A", sp_m), ca.MX.sym("b", nx)
    qr = ca.Function("qrsolve", [A, b], [ca.solve(A, b, "qr")])   # emits casadi_qr, casadi_qr_solve
    gen = ca.CodeGenerator("ni_gen.c", {"with_header": False})
    for f in (dae, jac, qr):
        gen.add(f)
    code = gen.dump()
    driver = DRIVER_C
    where = {(r, c): k for k, (r, c) in enumerate(zip(sp_m.row(), sp_m.get_col()))}
    V, R, prinv, pc = sp_m.qr_sparse(True)        # the patterns LinsolQr factorises with
    arrays = [np.array([where[(r, c)] for r, c in zip(sp_j.row(), sp_j.get_col())], dtype=np.int64),
              np.array([where[(i, i)] for i in range(nx)], dtype=np.int64)] + \
        [np.array(s.compress(), dtype=np.int64) for s in (sp_m, V, R)] + \
        [np.array(prinv, dtype=np.int64), np.array(pc, dtype=np.int64)]
    sizes = np.array([nx, sp_j.nnz(), sp_m.nnz(), V.nnz(), R.nnz(),
                      max(dae.sz_iw(), jac.sz_iw()), max(dae.sz_w(), jac.sz_w())], dtype=np.int64)
    digest = hashlib.sha256((code + "\0" + driver).encode()).hexdigest()
    return {"nx": nx, "files": {"cvodes_driver.c": driver, "ni_gen.c": code}, "arrays": arrays,
            "sizes": sizes, "structure": {"kind": "ni_cvodes", "source": digest}}


class DirectRunner:
    """One compiled driver for one model structure (the right-hand side of ``integrator``).

    Parameters
    ----------
    integrator : casadi.Function
        A CVODES integrator of the NI (:func:`gearhbm.numerics.integrate`); only its ``daeF``
        and ``jacF`` are used, so one runner serves every output grid of that model structure.
    library : a loaded library of these sources (from the compiled cache), or None to load or build it.
    sources : ``_sources(integrator)`` when the caller has generated them already.
    """

    def __init__(self, integrator: ca.Function, library=None, sources: dict | None = None):
        src = _sources(integrator) if sources is None else sources
        self.nx, self.structure = src["nx"], src["structure"]
        self._arrays = src["arrays"]
        self._patterns = (ctypes.c_void_p * 7)(*[a.ctypes.data for a in self._arrays])
        self._sizes = src["sizes"]
        if library is not None:
            self.library, self.seconds, self.loaded = library, 0.0, True
        else:
            self.library, self.seconds, self.loaded = compiled.load_or_build_library(
                src["files"], NAME, self.structure, _LINK, ctypes.CDLL)
        lib = self.library
        if lib.gh_probe() != 0:
            raise compiled.CompileError("CVODES memory layout not recognised")
        lib.gh_integrate.restype = ctypes.c_int
        lib.gh_integrate.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p,
                                     ctypes.c_double, ctypes.c_double, ctypes.c_long, ctypes.c_void_p,
                                     ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        self.checked: set = set()

    def integrate(self, x0, P, tout, rtol: float, atol: float, method: str, max_steps: int) -> np.ndarray:
        """States (len(tout), nx) at the output times, from x0 at s = 0; raises :class:`DirectFailure`."""
        x0 = np.ascontiguousarray(x0, dtype=float).ravel()
        P = np.ascontiguousarray(P, dtype=float).ravel()
        tout = np.ascontiguousarray(tout, dtype=float).ravel()
        out = np.empty((tout.size, self.nx))
        stats = np.zeros(4, dtype=np.int64)
        flag = self.library.gh_integrate(_LMM[method], x0.ctypes.data, P.ctypes.data, int(tout.size),
                                         tout.ctypes.data, float(rtol), float(atol), int(max_steps),
                                         self._sizes.ctypes.data, ctypes.cast(self._patterns, ctypes.c_void_p),
                                         out.ctypes.data, stats.ctypes.data)
        if flag < 0:
            raise DirectFailure(flag)
        return out


# --- which runner, when -------------------------------------------------------------------------
# Per model structure key (type(model), shape): a DirectRunner, or None once it failed, and the
# CasADi integration time charged to it so far.
_SPENT: dict = {}
_UNSAVED: dict = {}
_SOURCES: dict = {}          # per key: the generated sources (their "structure" keys the cache)
_COMPILE_SECONDS: list = []


def _forget() -> None:
    _save_usage()
    _SPENT.clear()
    _SOURCES.clear()


_RUNNERS: dict = caches.register("ni_direct", {}, on_clear=_forget)


def clear() -> None:
    """Forget every runner and the time charged (libraries stay in the compiled cache)."""
    caches.clear("ni_direct")


def state(key) -> str:
    """How this structure is integrated: ``"direct"`` (a runner is in use), ``"casadi"`` (the
    runner failed: CasADi from now on) or ``"undecided"`` (CasADi until a compile pays or a
    cached library is found)."""
    if key not in _RUNNERS:
        return "undecided"
    return "casadi" if _RUNNERS[key] is None else "direct"


def charged_seconds(key) -> float:
    """CasADi integration time charged to this structure (this process and recorded ones)."""
    return _SPENT.get(key, 0.0)


def _available() -> bool:
    return sys.platform.startswith("linux") and compile_policy() != "never"


def expected_compile_seconds() -> float:
    """Mean of this process's driver compiles, DEFAULT_COMPILE_SECONDS before the first."""
    return sum(_COMPILE_SECONDS) / len(_COMPILE_SECONDS) if _COMPILE_SECONDS else DEFAULT_COMPILE_SECONDS


def _build(key, integrator, library=None):
    try:
        r = DirectRunner(integrator, library, _SOURCES.get(key))
    except (compiled.CompileError, OSError, AttributeError, RuntimeError, KeyError, ValueError) as err:
        _log.warning("the direct CVODES driver is not available (%s); NI stays on casadi.integrator",
                     str(err).splitlines()[0] if str(err) else type(err).__name__)
        r = None
    else:
        if not r.loaded:
            _COMPILE_SECONDS.append(r.seconds)
    _RUNNERS[key] = r
    return r


def runner(key, integrator: ca.Function):
    """The :class:`DirectRunner` for this model structure, or None (use ``integrator``).

    ``key`` names the structure (the NI uses ``(type(model), model.shape)``); ``integrator``
    is a CasADi CVODES integrator of it. A runner is returned when its library is in the
    compiled cache, or once :func:`charge` has counted a compile's worth of CasADi time
    (at once with ``GEARHBM_COMPILE=eager``).
    """
    if not _available():          # GEARHBM_COMPILE=never (read at each call) or not Linux
        return None
    if key in _RUNNERS:
        return _RUNNERS[key]
    if compile_policy() == "eager":
        return _build(key, integrator)
    if key not in _SOURCES:
        try:
            _SOURCES[key] = _sources(integrator)      # a few ms: codegen, no compile (kept for the build)
        except (RuntimeError, KeyError, ValueError) as err:      # a CasADi without daeF/jacF?
            _log.warning("the direct CVODES driver cannot be generated here (%s); NI stays on "
                         "casadi.integrator", str(err).splitlines()[0] if str(err) else type(err).__name__)
            _RUNNERS[key] = None
            return None
        _SPENT[key] = compiled.interpreted_seconds(NAME, _SOURCES[key]["structure"])
    lib = compiled.load(NAME, dict(_SOURCES[key]["structure"], link_args=list(_LINK)), ctypes.CDLL)
    if lib is not None or _SPENT[key] >= expected_compile_seconds():
        return _build(key, integrator, lib)
    return None


def charge(key, seconds: float) -> None:
    """Count ``seconds`` of CasADi integration of this structure towards a compile."""
    if key in _SOURCES and _RUNNERS.get(key, False) is False:
        _SPENT[key] = _SPENT.get(key, 0.0) + seconds
        _UNSAVED[key] = _UNSAVED.get(key, 0.0) + seconds


def self_check(key, r: DirectRunner, integrator: ca.Function, tout, x0, P, opts) -> bool:
    """Run ``integrator`` and ``r`` on the same short problem; False (and the runner dropped for
    this key) unless the states agree to the last bit. Done once per options in a process."""
    what = (opts.rtol, opts.atol, opts.method, opts.max_steps)
    if what in r.checked:
        return True
    a = np.array(integrator(x0=x0, p=P)["xf"], dtype=float).reshape(r.nx, -1).T
    try:
        b = r.integrate(x0, P, tout, opts.rtol, opts.atol, opts.method, opts.max_steps)
    except DirectFailure:
        b = None
    if b is None or not np.array_equal(a, b):
        _log.warning("the direct CVODES driver does not reproduce casadi.integrator here; NI stays on it")
        _RUNNERS[key] = None
        return False
    r.checked.add(what)
    return True


def run(key, integrator: ca.Function, check, x0, P, tout, opts) -> np.ndarray:
    """States (len(tout), nx) at the output times ``tout`` of ``integrator``, from x0 at s = 0.

    By the direct driver when :func:`runner` gives one and it passed :func:`self_check` on
    ``check()`` = (a short integrator of the same structure, its output times); otherwise by
    ``integrator`` itself, whose time is charged (:func:`charge`). Errors: RuntimeError from
    CasADi, or :class:`DirectFailure` (a RuntimeError) with CasADi's wording.
    """
    r = runner(key, integrator)
    if r is not None and self_check(key, r, *check(), x0, P, opts):
        return r.integrate(x0, P, tout, opts.rtol, opts.atol, opts.method, opts.max_steps)
    t0 = time.perf_counter()
    X = np.array(integrator(x0=x0, p=P)["xf"], dtype=float)
    charge(key, time.perf_counter() - t0)
    return X.reshape(X.shape[0], -1).T


@atexit.register
def _save_usage() -> None:
    """Record the CasADi integration time not yet recorded, for later processes' rent-or-buy."""
    for key, sec in list(_UNSAVED.items()):
        if sec > 0 and key in _SOURCES and _RUNNERS.get(key) is None:
            compiled.add_interpreted_seconds(NAME, _SOURCES[key]["structure"], sec)
        _UNSAVED[key] = 0.0
