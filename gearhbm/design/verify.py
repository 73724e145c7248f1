"""Verification of a design: the honest objective, by continuation with Floquet stability and NI.

The NLP only knows the solutions it was warm-started on; :func:`verify_design` measures the
design anew (every stable HB solution in the band and the NI sweeps up and down), and
:func:`response_rows` writes what it found as long-format table rows.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gearhbm.design.objective import Objective
from gearhbm.design.problem import DesignProblem


@dataclass
class Verification:
    d: np.ndarray
    objective: float                 # max of the three below (peak) or band mean (average)
    hbm_stable: float                # max over stable HB solutions in the band
    ni_up: float | None
    ni_down: float | None
    unstable_fraction: float         # share of band points with no stable period-1 solution
    branch: object = None
    sweeps: dict = field(default_factory=dict)

    def as_row(self) -> dict:
        return {"verified_objective": self.objective, "verified_hbm_stable": self.hbm_stable,
                "verified_ni_up": np.nan if self.ni_up is None else self.ni_up,
                "verified_ni_down": np.nan if self.ni_down is None else self.ni_down,
                "unstable_fraction": self.unstable_fraction}


def verify_design(problem: DesignProblem, d, ni=None, progress=None, branch=None) -> Verification:
    """Honest objective of design d: continuation with Floquet stability, and NI sweeps.

    ``problem`` should be built on the exact model (the NLP's may be smoothed). ``ni`` is a
    config.NiSection (or None: HBM only). Every stable HB solution in the band counts (the
    worst case over coexisting stable motions), and so does every NI point, period-1 or not:
    where no stable period-1 motion exists, NI is the only measure of what the gearbox does.
    """
    obj = problem.objective
    lo, hi = obj.band
    d = np.asarray(d, dtype=float)
    br = problem.continuation_at(d) if branch is None else branch   # branch: reuse a verification
    lam = np.asarray(br.param)
    inb = (lam >= lo) & (lam <= hi)
    st = np.asarray(br.stable, bool) if br.stable is not None else np.ones(len(lam), bool)
    y = obj.evaluate(br.rms(obj.rms_harmonics))
    ok = inb & st
    # The band ends, interpolated: a step of the branch may span the whole band.
    ends = [obj.evaluate(problem.response(x)[1]) for e in (lo, hi) for x in problem.branch_solutions(br, d, e)]
    vals = list(y[ok]) + [float(v) for v in ends]
    hbm = float(np.max(vals)) if vals else np.nan
    grid = np.linspace(lo, hi, 121)
    covered = [any(st[i] and st[i + 1] and (lam[i] - g) * (lam[i + 1] - g) <= 0 for i in range(len(lam) - 1))
               for g in grid]
    sweeps, ni_max = {}, {}
    if ni is not None:
        from gearhbm.numerics.integrate import sweep
        from gearhbm.model.equations import GearTrainModel
        model = GearTrainModel(problem.space.params(d, problem.hb.model.params), smoothing=ni.smoothing)
        a, b = problem.cont_range
        n = max(int(round((b - a) / ni.step)), 1)
        lams = np.round(np.linspace(a, b, n + 1), 12)
        for direction in ni.directions:
            res = sweep(model, lams if direction == "up" else lams[::-1], direction=direction,
                        options=ni.make_options(), progress=progress)
            sweeps[direction] = res
            m = (res.Lambda >= lo) & (res.Lambda <= hi)
            ni_max[direction] = float(np.max(obj.evaluate(res.rms[m]))) if m.any() else np.nan
    if br.status != "completed" or lam.max() < hi:
        # The branch did not cross the band (it turned back or stopped): not verified.
        return Verification(d=d, objective=np.nan, hbm_stable=np.nan, ni_up=None, ni_down=None,
                            unstable_fraction=1 - float(np.mean(covered)), branch=br, sweeps=sweeps)
    if obj.measure == "peak":
        value = float(np.nanmax([hbm, *ni_max.values()]))
    else:
        ys = [obj.evaluate(s.rms[(s.Lambda >= lo) & (s.Lambda <= hi)]) for s in sweeps.values()]
        value = float(np.mean(np.max(ys, axis=0))) if ys else float(np.mean(y[ok]))
    return Verification(d=d, objective=value, hbm_stable=hbm, ni_up=ni_max.get("up"),
                        ni_down=ni_max.get("down"), unstable_fraction=1 - float(np.mean(covered)),
                        branch=br, sweeps=sweeps)


def response_rows(label: str, v: Verification, objective: Objective) -> list[dict]:
    """Long-format rows (design, source, Lambda, stable, p_rms, y) of a verification."""
    rows = []
    br = v.branch
    rms = br.rms(objective.rms_harmonics)
    st = np.asarray(br.stable, int) if br.stable is not None else np.full(len(br), -1)
    y = objective.evaluate(rms)
    for i in range(len(br)):
        rows.append({"design": label, "source": "hbm", "Lambda": float(br.param[i]), "stable": int(st[i]),
                     "period": 1,
                     **{f"p{j + 1}_rms": float(rms[i, j]) for j in range(rms.shape[1])}, "y": float(y[i])})
    for direction, s in v.sweeps.items():
        ys = objective.evaluate(s.rms)
        for i in range(len(s.Lambda)):
            rows.append({"design": label, "source": f"ni_{direction}", "Lambda": float(s.Lambda[i]),
                         "stable": -1, "period": int(s.period[i]),
                         **{f"p{j + 1}_rms": float(s.rms[i, j]) for j in range(s.rms.shape[1])},
                         "y": float(ys[i])})
    return rows
