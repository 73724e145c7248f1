"""The single gear pair with parametric stiffness, by gearhbm and by an established HB code.

    p'' + 0.1 p' + (1 + 0.2 cos(W t)) g(p) = 0.1,   g = dead zone of half backlash 1,
    W from 0.5 to 3, 15 harmonics.

    python benchmarks/bench_gear_pair_hb.py [--other-python PATH] [--iterate]

First the cost of one Newton iterate (residual and exact Jacobian at R = 15, Q = 256) by gearhbm
(folded sample grid), by gearhbm on the plain grid with the sparse operators and with the dense
AFT operators of before issue 13 item 3 (``DenseOperatorIterate``; these two checked
bit-identical, the folded one to 1e-13), and by a plain NumPy/BLAS evaluation of the same
equations (``NumpyIterate``, unfolded: the issue's reference), checked to agree.

gearhbm: pseudo-arclength continuation in W through the folds, Floquet stability at every point
(and once without). The other code: mousai 0.3.1 (PyPI, J. Slater; `hb_time`, time-domain HB
with scipy's newton_krylov, second-order form, no continuation), stepped over a W grid of 0.01
with each solution the start of the next. pyvib is not on PyPI and NLvib is MATLAB, so neither
could be run. mousai is run in the interpreter given by --other-python (default: a `python`
that can import it, e.g. a venv made with `pip install mousai scipy`), because it pins its own
numpy/scipy. Agreement: the rms of harmonics 1..3 at each mousai point against the nearest
gearhbm branch point within 0.005 in W.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time

import numpy as np

# Compile the Floquet kernels at once (the warm-up branch below is too short to pay a compile
# under the default rent-or-buy rule), so the timed branch runs compiled code as before.
os.environ.setdefault("GEARHBM_COMPILE", "eager")

import gearhbm  # noqa: E402
from gearhbm import fourier
from gearhbm.numerics.continuation import ContinuationOptions, continuation
from gearhbm.numerics.floquet import FloquetOptions
from gearhbm.numerics.hb_functions import BufferedCall
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.model.params import ModelParams

R, W0, W1 = 15, 0.5, 3.0

MOUSAI = r"""
import json, sys, time, warnings
import numpy as np, scipy, mousai as ms
warnings.simplefilter("ignore")
R, W = %d, np.round(np.arange(%r, %r + 1e-9, 0.01), 6)
def g(x):
    return np.where(x > 1, x - 1, np.where(x < -1, x + 1, 0.0))
def f(x, v, params):
    t, w = params["cur_time"], params["omega"]
    return np.array([[float(-0.1 * v[0] - (1 + 0.2 * np.cos(w * t)) * g(x[0]) + 0.1)]])   # a column
x0 = np.full((1, 2 * R + 1), 1.1)
out = []
t0 = time.perf_counter()
for w in W:
    try:
        t, x, e, amps, ph = ms.hb_time(f, x0, omega=w, num_harmonics=R, eqform="second_order")
        ok = bool(np.all(np.isfinite(x))) and float(np.max(np.abs(e))) < 1e-6
    except Exception:
        ok = False
    if ok:
        X = np.fft.rfft(x[0]) / x.shape[1] * 2
        out.append([float(w), float(np.sqrt(np.sum(np.abs(X[1:4]) ** 2)))])
        x0 = x
print(json.dumps({"seconds": time.perf_counter() - t0, "tried": len(W), "points": out,
                  "versions": {"mousai": getattr(ms, "__version__", "?"), "numpy": np.__version__,
                               "scipy": scipy.__version__, "python": sys.version.split()[0]}}))
""" % (R, W0, W1)


def ours(stability: bool):
    p = ModelParams(stiffness=[[1.0]], damping=[[0.1]], force=[0.1], backlash=[1.0],
                    mesh_stiffness=[[[0.2, 0.0]]])
    hb = HarmonicBalance(gearhbm.GearTrainModel(p, smoothing=0.0), harmonics=R, time_points=256)
    kw = dict(options=ContinuationOptions(ds=0.01), stability=FloquetOptions() if stability else None)
    continuation(hb, "Lambda", W0, W0 + 0.05, **kw)                # build and compile once
    t0 = time.perf_counter()
    br = continuation(hb, "Lambda", W0, W1, **kw)
    return br, time.perf_counter() - t0


class NumpyIterate:
    """The same residual and exact Jacobian as ``HarmonicBalance`` (sampled AFT, one mesh, exact
    dead zone) in plain NumPy/BLAS: the per-Newton-iterate baseline of issue 13.

    r = S (w0^2 D^2 x + w0 c D x + w A[kappa g(E x)] - f),
    J = S (w0^2 D^2 + w0 c D + w (A * (kappa g'(E x))) @ E), S = diag(1 / (1 + (k w0)^2)),
    with every constant matrix precomputed, so an iterate is two GEMVs, one GEMM and a few
    elementwise passes over the Q samples.
    """

    def __init__(self, hb: HarmonicBalance):
        if hb.n_mesh != 1 or hb.aft != "sampled" or hb.model.smoothing != 0:
            raise ValueError("the NumPy baseline covers the single mesh, sampled AFT, exact dead zone")
        self.hb, R, Q = hb, hb.R, hb.Q
        self.E = fourier.synthesis_matrix(R, Q)
        self.A = fourier.analysis_matrix(R, Q)
        D = fourier.derivative_matrix(R)
        self.D, self.D2 = D, D @ D
        self.k = fourier.harmonic_orders(R).astype(float)
        self.tau = fourier.sample_angles(Q)
        self.key = None

    def _constants(self, P):
        """Parameter-dependent constants (once per P, like CasADi's inputs)."""
        s = self.hb.model.layout.split(np.asarray(P, dtype=float))
        w0 = float(P[0]) / (self.hb.q * self.hb.m)
        K = self.hb.model.shape.n_stiffness_harmonics
        kap = np.ones_like(self.tau)
        for h in range(K):
            a, b = s["kh"][0][h]
            kap = kap + float(a) * np.cos((h + 1) * self.hb.q * self.hb.m * self.tau) \
                + float(b) * np.sin((h + 1) * self.hb.q * self.hb.m * self.tau)
        f = np.zeros(self.hb.nc)
        f[0] = float(s["f"][0]) if np.ndim(s["f"]) else float(s["f"])
        c, w, b = float(s["C"][0][0]), float(s["W"][0][0]), float(s["b"][0])
        scale = 1 / (1 + (self.k * w0) ** 2)
        lin = (w0 ** 2 * self.D2 + w0 * c * self.D) * scale[:, None]
        self.c = (w0, kap, f, w, b, scale, lin)

    def __call__(self, x, P):
        key = P.tobytes()
        if key != self.key:
            self._constants(P)
            self.key = key
        w0, kap, f, w, b, scale, lin = self.c
        p = self.E @ x
        g = np.maximum(p - b, 0.0) + np.minimum(p + b, 0.0)
        slope = (np.abs(p) > b).astype(float)
        r = lin @ x + scale * (w * (self.A @ (kap * g)) - f)
        J = lin + (scale * w)[:, None] * ((self.A * (kap * slope)) @ self.E)
        return r, J


class DenseOperatorIterate:
    """gearhbm's iterate as it was before issue 13 item 3 (every entry of the product operator T,
    D and D^2 stored, B = repmat(b), the plain sample grid), through the same buffered call and
    the old Lambda test: the "before" of the same run. ``fold=False, sparse_operators=True``:
    the sparse operators on the plain grid (issue 13 item 3 before the folded grid), the same
    doubles as the dense ones."""

    def __init__(self, hb: HarmonicBalance, sparse_operators: bool = False):
        f = hb.build_functions(sparse_operators=sparse_operators, fold=False).jacobian_lambda
        n, m = hb.n, hb.model.layout.size
        self.n, self.e = n, np.eye(m)[0]
        self.call = BufferedCall(f, [n, m], [n, n * n, n])

    def __call__(self, x, P, dP):
        assert dP[0] == 1.0 and np.array_equal(dP, self.e)
        r, J, jp = self.call(x, P)
        return r, J.reshape(self.n, self.n, order="F"), jp


def per_iterate(repeat: int = 2000):
    """Seconds per residual + Jacobian evaluation at R = 15, Q = 256: gearhbm (now, on the plain
    grid with the sparse operators, and with the dense operators of before) and NumPy/BLAS; and
    the largest relative differences of now to before and to NumPy."""
    p = ModelParams(stiffness=[[1.0]], damping=[[0.1]], force=[0.1], backlash=[1.0],
                    mesh_stiffness=[[[0.2, 0.0]]])
    hb = HarmonicBalance(gearhbm.GearTrainModel(p, smoothing=0.0), harmonics=R, time_points=256)
    P = np.asarray(hb.model.P(1.3), dtype=float).ravel()
    x = np.zeros(hb.n)
    x[[0, 1, 2, 3]] = [1.0, 1.2, 0.3, 0.1]              # crosses both sides of the clearance
    dP = np.zeros(P.size)
    dP[0] = 1.0
    npi = NumpyIterate(hb)
    old = DenseOperatorIterate(hb)
    plain = DenseOperatorIterate(hb, sparse_operators=True)
    r0, J0 = hb.jacobian(x, P, dP)[:2]
    r1, J1 = npi(x, P)
    r2, J2 = old(x, P, dP)[:2]
    r3, J3 = plain(x, P, dP)[:2]
    if not (np.array_equal(r3, r2) and np.array_equal(J3, J2)):
        raise AssertionError("sparse and dense operators disagree (they must give the same doubles)")

    def rel(r, J):
        return max(np.abs(r - r0).max() / np.abs(r0).max(), np.abs(J - J0).max() / np.abs(J0).max())
    agree, folded = rel(r1, J1), rel(r2, J2)
    if folded > 1e-13:
        raise AssertionError(f"the folded grid differs from the plain one by {folded:.1e} relative")

    def best(fn):
        out = np.inf
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(repeat):
                fn(x, P)
            out = min(out, (time.perf_counter() - t0) / repeat)
        return out
    t_ours, t_plain, t_old, t_np = np.inf, np.inf, np.inf, np.inf
    for _ in range(2):      # interleaved, so a change of load hits all four
        t_ours = min(t_ours, best(lambda x, P: hb.jacobian(x, P, dP)))
        t_plain = min(t_plain, best(lambda x, P: plain(x, P, dP)))
        t_old = min(t_old, best(lambda x, P: old(x, P, dP)))
        t_np = min(t_np, best(npi))
    return t_ours, t_plain, t_old, t_np, agree, folded


def find_other_python(given: str | None) -> str | None:
    for py in ([given] if given else []) + ["/tmp/hbvenv/bin/python", shutil.which("python3") or ""]:
        if py and os.path.exists(py) and \
                subprocess.run([py, "-c", "import mousai"], capture_output=True).returncode == 0:
            return py
    return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--other-python", default=None, help="interpreter that can import mousai")
    ap.add_argument("--iterate", action="store_true", help="only the per-iterate comparison with NumPy")
    a = ap.parse_args()
    load = os.getloadavg()[0]
    t_ours, t_plain, t_old, t_np, agree, folded = per_iterate()
    print(f"per Newton iterate (residual + Jacobian, R = {R}, Q = 256; load {load:.2f}, "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}): "
          f"gearhbm {t_ours * 1e6:.1f} us (plain grid, sparse operators: {t_plain * 1e6:.1f} us, "
          f"{t_plain / t_ours:.2f}x; dense operators as before: {t_old * 1e6:.1f} us, "
          f"{t_old / t_ours:.2f}x; {folded:.1e} relative from before), NumPy/BLAS baseline "
          f"{t_np * 1e6:.1f} us (gearhbm / NumPy = {t_ours / t_np:.2f}; same numbers to {agree:.1e} relative)")
    if a.iterate:
        return
    br, t = ours(True)
    br0, t0 = ours(False)
    tab = br.table(3)
    print(f"gearhbm {gearhbm.__version__}: R = {R}, Q = 256, exact dead zone, continuation W = {W0}..{W1}")
    print(f"  with Floquet stability: {len(br)} points in {t:.2f} s = {1e3 * t / len(br):.2f} ms/point, "
          f"{len(br.special_points)} special points ({', '.join(sorted({s.kind for s in br.special_points}))})")
    print(f"  without stability:      {len(br0)} points in {t0:.2f} s = {1e3 * t0 / len(br0):.2f} ms/point")
    py = find_other_python(a.other_python)
    if py is None:
        print("mousai: not importable by any interpreter found (pip install mousai scipy in a venv, then "
              "--other-python); pyvib is not on PyPI and NLvib is MATLAB: no other HB code was run")
        return
    res = json.loads(subprocess.run([py, "-c", MOUSAI], capture_output=True, text=True, check=True).stdout)
    pts = np.array(res["points"]) if res["points"] else np.zeros((0, 2))
    print(f"mousai {res['versions']['mousai']} (numpy {res['versions']['numpy']}, scipy {res['versions']['scipy']}, "
          f"python {res['versions']['python']}; run as {py}): hb_time, {R} harmonics, W step 0.01")
    print(f"  {len(pts)} of {res['tried']} points converged in {res['seconds']:.2f} s = "
          f"{1e3 * res['seconds'] / max(1, res['tried']):.1f} ms/point tried")
    lam, rms = np.asarray(tab["Lambda"]), np.asarray(tab["p1_rms"])
    diffs = []
    for w, r in pts:
        near = np.abs(lam - w) < 0.005
        if near.any():
            diffs.append(np.min(np.abs(rms[near] - r)) / max(r, 1e-12))
    if diffs:
        print(f"  rms against the nearest gearhbm point: median {np.median(diffs):.2e}, max {np.max(diffs):.2e} (relative)")
    print(f"time per point, mousai / gearhbm (with stability): {res['seconds'] / max(1, res['tried']) / (t / len(br)):.1f}")


if __name__ == "__main__":
    sys.exit(main())
