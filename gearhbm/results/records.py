"""Result records: plain dataclasses of arrays that save to open formats.

Response measures follow the paper (section 4.1): A_r is the amplitude of harmonic r, and the
paper's rms is p_rms = sqrt(sum_{r=1}^{N} A_r^2) with no factor 1/2 (N = 3 by default). For a
train, p{l}_rms is taken at mesh orders: the first N harmonics of mesh l's own frequency
n_l Lambda (and on a period-m motion their 1/m subharmonics; :func:`mesh_order_rms`), which is
the paper's number when n_l = 1. The true RMS of the fluctuation, sqrt(sum A_r^2 / 2) over every
harmonic, is reported beside it as ``p*_rms_true``.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gearhbm import fourier
from gearhbm.results.status import Status

# What p{l}_rms sums: "mesh", the first harmonics of each mesh's own frequency (the issue's
# definition, equal to the paper's for n_l = 1), or "fundamental", the first harmonics of
# Lambda / q whatever the mesh (the paper's own rule, as printed for its Fig. 10 with n = 2).
RMS_ORDERS = ("mesh", "fundamental")

# Labels of the contact-regime codes 0, 1, 2 of contact_regime (tables, summaries, figures).
CONTACT_LABELS = ("no_impact", "single_sided", "double_sided")


def paper_rms(amps: np.ndarray, n_harmonics: int = 3) -> np.ndarray:
    """sqrt(sum_{r=1}^{N} A_r^2) along the last axis."""
    a = np.asarray(amps, dtype=float)[..., :n_harmonics]
    return np.sqrt(np.sum(a**2, axis=-1))


def mesh_order_rms(amps: np.ndarray, grid=None, n_harmonics: int = 3, period_multiple: int = 1) -> np.ndarray:
    """p_rms at mesh orders from amplitudes (..., L, H) of orders 1..H of Lambda / (q m).

    ``grid`` is ``ModelParams.rms_grid()``: per coordinate (spacing, unit), summing the bins
    spacing, 2 spacing, ... <= n_harmonics * unit * m (orders above H are not in the basis and
    are left out). None is the paper's rule for every coordinate: orders 1 .. n_harmonics * m.
    """
    if grid is None:
        return paper_rms(amps, n_harmonics * period_multiple)
    a = np.asarray(amps, dtype=float)
    bins = rms_bins(grid, a.shape[-2], n_harmonics, period_multiple, a.shape[-1])
    out = [np.sqrt(np.sum(a[..., l, b.start - 1:b.stop - 1:b.step] ** 2, axis=-1)) for l, b in enumerate(bins)]
    return np.stack(out, axis=-1)


def rms_bins(grid, n_mesh: int, n_harmonics: int, period_multiple: int, R: int) -> list[range]:
    """Per coordinate, the orders (1..R) of Lambda / (q m) that :func:`mesh_order_rms` sums."""
    grid = grid or ((1, 1),) * n_mesh
    return [range(s, min(n_harmonics * u * period_multiple, R) + 1, s) for s, u in grid]


def rms_unit(grid) -> int:
    """The highest order of Lambda / q that the rms of `grid` reaches per harmonic (1: the paper's)."""
    return 1 if grid is None else max(u for _, u in grid)


def true_rms(amps: np.ndarray) -> np.ndarray:
    a = np.asarray(amps, dtype=float)
    return np.sqrt(0.5 * np.sum(a**2, axis=-1))


def contact_regime(p_samples: np.ndarray, backlash: np.ndarray, linear=None) -> np.ndarray:
    """Per mesh: 0 no tooth separation, 1 single-sided impact (loss of contact only),
    2 double-sided impact (back-side contact), from time samples p of shape (..., L, Q).

    The loaded flank is the side of the mean displacement. ``linear`` (optional, one bool per
    coordinate) marks shaft elements, which have no clearance: their regime is 0.
    """
    p = np.asarray(p_samples, dtype=float)
    if p.ndim == 1:
        p = p[None, :]
    b = np.asarray(backlash, dtype=float)[:, None]
    side = np.where(np.mean(p, axis=-1, keepdims=True) >= 0, 1.0, -1.0)
    q = p * side
    sep = np.any(q < b, axis=-1)
    back = np.any(q < -b, axis=-1)
    out = np.where(back, 2, np.where(sep, 1, 0))
    if linear is not None:
        out = np.where(np.asarray(linear, dtype=bool), 0, out)
    return out


@dataclass
class SpecialPoint:
    kind: str                 # fold | period_doubling | neimark_sacker | branch_point
    index: int                # branch row just before the point
    param: float
    x: np.ndarray
    rms: np.ndarray
    multiplier: complex | None = None
    located: bool = True      # False when only bracketed, not refined

    def __repr__(self) -> str:
        mu = "" if self.multiplier is None else f", multiplier={complex(self.multiplier):.4g}"
        return (f"SpecialPoint({self.kind}, param={self.param:.6g}, index={self.index}{mu}"
                f"{'' if self.located else ', bracketed only'})")

    def as_row(self, pname: str, n_mesh: int, rms=None) -> dict:
        """A row of special_points.csv; ``rms`` replaces the stored one (the branch's rule)."""
        rms = self.rms if rms is None else rms
        row = {"kind": self.kind, pname: self.param}
        for i in range(n_mesh):
            row[f"p{i + 1}_rms"] = float(rms[i])
        row["multiplier_re"] = np.nan if self.multiplier is None else float(np.real(self.multiplier))
        row["multiplier_im"] = np.nan if self.multiplier is None else float(np.imag(self.multiplier))
        row["index"] = self.index
        row["located"] = int(self.located)
        return row


@dataclass
class Branch:
    """A continuation branch of periodic solutions, one row per point."""

    parameter: str
    param: np.ndarray
    x: np.ndarray                        # (N, L*(2R+1)) HB coefficients
    n_mesh: int
    harmonics: int
    period_multiple: int = 1             # m: fundamental = Lambda / (q m)
    ratio_den: int = 1
    stable: np.ndarray | None = None
    rms_grid: tuple | None = None        # ModelParams.rms_grid(): where p{l}_rms looks (None: paper)
    multipliers: np.ndarray | None = None  # (N, 2L) complex
    liouville_error: np.ndarray | None = None
    contact: np.ndarray | None = None    # (N, L) int codes
    n_newton: np.ndarray | None = None
    ds: np.ndarray | None = None
    special_points: list = field(default_factory=list)
    status: Status = Status.COMPLETED    # how the continuation ended (see results.status)
    message: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.status = Status(self.status)    # plain strings (files, older callers) become Status
        if self.rms_grid is not None:
            self.rms_grid = tuple(tuple(int(v) for v in g) for g in self.rms_grid)

    def __len__(self):
        return len(self.param)

    @property
    def success(self) -> bool:
        """The branch covers what was asked (the range, or a closed loop)."""
        return self.status.success

    def __repr__(self) -> str:
        n = len(self)
        rng = f"{float(np.min(self.param)):.6g}..{float(np.max(self.param)):.6g}" if n else "empty"
        kinds = {}
        for s in self.special_points:
            kinds[s.kind] = kinds.get(s.kind, 0) + 1
        sp = ", ".join(f"{k} x{v}" for k, v in kinds.items()) or "none"
        m = f", m={self.period_multiple}" if self.period_multiple != 1 else ""
        return (f"Branch({n} points, {self.parameter} {rng}, n_mesh={self.n_mesh}, R={self.harmonics}{m}, "
                f"stability={'yes' if self.stable is not None else 'no'}, special points: {sp}, "
                f"status={self.status.value!r})")

    def coefficients(self) -> np.ndarray:
        """(N, L, 2R+1)."""
        return np.asarray(self.x).reshape(len(self), self.n_mesh, 2 * self.harmonics + 1)

    def amplitudes(self) -> np.ndarray:
        return fourier.amplitudes(self.coefficients())

    def mean(self) -> np.ndarray:
        return self.coefficients()[..., 0]

    def rms(self, n_harmonics: int = 3, orders: str = "mesh") -> np.ndarray:
        """p_rms over the first n_harmonics harmonics of each mesh's frequency, with the 1/m
        subharmonics of a period-m branch (the same bins as the NI rms); ``orders =
        "fundamental"``: over harmonics of Lambda / q whatever the mesh (RMS_ORDERS)."""
        return self.rms_of(self.amplitudes(), n_harmonics, orders)

    def rms_of(self, amps: np.ndarray, n_harmonics: int = 3, orders: str = "mesh") -> np.ndarray:
        """:meth:`rms` of amplitudes on this branch's basis (a special point's, say)."""
        grid = self.rms_grid if orders == "mesh" else None
        return mesh_order_rms(amps, grid, n_harmonics, self.period_multiple)

    def special_rows(self, rms_harmonics: int = 3, orders: str = "mesh") -> list[dict]:
        """Rows of results/special_points.csv, their rms by the rule of :meth:`rms`."""
        shape = (self.n_mesh, 2 * self.harmonics + 1)
        rows = []
        for sp in self.special_points:
            amps = fourier.amplitudes(np.asarray(sp.x).reshape(shape))
            rows.append(sp.as_row(self.parameter, self.n_mesh, rms=self.rms_of(amps, rms_harmonics, orders)))
        return rows

    def mu_abs_max(self) -> np.ndarray:
        if self.multipliers is None:
            return np.full(len(self), np.nan)
        return np.max(np.abs(self.multipliers), axis=1)

    def table(self, rms_harmonics: int = 3, branch_id: int = 0, orders: str = "mesh") -> dict:
        """Columns of results/branch.csv (README, "Output files")."""
        N, L, R = len(self), self.n_mesh, self.harmonics
        amps, mean = self.amplitudes(), self.mean()
        cols = {"branch": np.full(N, branch_id), self.parameter: np.asarray(self.param)}
        rms = self.rms_of(amps, rms_harmonics, orders)
        for i in range(L):
            cols[f"p{i + 1}_rms"] = rms[:, i]
        for i in range(L):
            cols[f"p{i + 1}_mean"] = mean[:, i]
        for i in range(L):
            for r in range(R):
                cols[f"p{i + 1}_A{r + 1}"] = amps[:, i, r]
        tr = true_rms(amps)
        for i in range(L):
            cols[f"p{i + 1}_rms_true"] = tr[:, i]
        cols["stable"] = (np.asarray(self.stable, dtype=int) if self.stable is not None
                          else np.full(N, -1))
        cols["mu_abs_max"] = self.mu_abs_max()
        if self.contact is not None:
            cols["contact"] = np.array([CONTACT_LABELS[int(c)] for c in np.max(self.contact, axis=1)])
            for i in range(L):
                cols[f"p{i + 1}_contact"] = np.array([CONTACT_LABELS[int(c)] for c in self.contact[:, i]])
        if self.multipliers is not None:
            for j in range(self.multipliers.shape[1]):
                cols[f"mu{j + 1}_re"] = self.multipliers[:, j].real
                cols[f"mu{j + 1}_im"] = self.multipliers[:, j].imag
        if self.liouville_error is not None:
            cols["liouville_error"] = np.asarray(self.liouville_error)
        return cols

    def to_pandas(self, rms_harmonics: int = 3, orders: str = "mesh"):
        """The columns of :meth:`table` as a pandas DataFrame (needs pandas)."""
        return _data_frame(self.table(rms_harmonics, orders=orders), "Branch")

    # --- persistence ---------------------------------------------------------------------------
    def save(self, path) -> None:
        arrays = {"param": self.param, "x": self.x, "stable": self.stable, "multipliers": self.multipliers,
                  "liouville_error": self.liouville_error, "contact": self.contact,
                  "n_newton": self.n_newton, "ds": self.ds}
        meta = {"parameter": self.parameter, "n_mesh": self.n_mesh, "harmonics": self.harmonics,
                "period_multiple": self.period_multiple, "ratio_den": self.ratio_den,
                "status": self.status.value, "message": self.message,
                # wall time differs from run to run: kept in memory, not in the file, so that a
                # rerun writes the same bytes
                "meta": {k: v for k, v in self.meta.items() if k != "wall_time"},
                "special_points": [{"kind": s.kind, "index": s.index, "param": s.param,
                                    "x": np.asarray(s.x).tolist(), "rms": np.asarray(s.rms).tolist(),
                                    "multiplier": None if s.multiplier is None else
                                    [float(np.real(s.multiplier)), float(np.imag(s.multiplier))],
                                    "located": s.located} for s in self.special_points]}
        if self.rms_grid is not None:          # absent for the paper's rule: older files stay the same
            meta["rms_grid"] = [list(g) for g in self.rms_grid]
        _save_pair(path, arrays, meta)

    @classmethod
    def load(cls, path) -> "Branch":
        arrays, meta = _load_pair(path)
        sps = [SpecialPoint(kind=s["kind"], index=s["index"], param=s["param"], x=np.array(s["x"]),
                            rms=np.array(s["rms"]),
                            multiplier=None if s["multiplier"] is None else complex(*s["multiplier"]),
                            located=s["located"]) for s in meta.pop("special_points")]
        return cls(special_points=sps, **meta, **arrays)


def _save_pair(path, arrays: dict, meta: dict) -> None:
    """``path.npz`` (the arrays that are set; deterministic bytes) and ``path.json`` (metadata)."""
    from gearhbm.io import atomic_write_bytes, atomic_write_text, npz_bytes
    path = Path(path)
    atomic_write_bytes(path.with_suffix(".npz"), npz_bytes({k: v for k, v in arrays.items() if v is not None}))
    atomic_write_text(path.with_suffix(".json"), json.dumps(meta, indent=1, default=_jsonable))


def _load_pair(path):
    path = Path(path)
    meta = json.loads(path.with_suffix(".json").read_text())
    with np.load(path.with_suffix(".npz")) as z:
        arrays = {k: z[k] for k in z.files}
    return arrays, meta


def _jsonable(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    return str(o)


@dataclass
class SweepResult:
    """Numerical-integration frequency sweep: one row per parameter value."""

    direction: str
    Lambda: np.ndarray
    rms: np.ndarray            # (N, L) paper rms over the same harmonics as the HBM
    mean: np.ndarray           # (N, L)
    period: np.ndarray         # (N,) 1, 2, ... ; 0 = not periodic
    amplitudes: np.ndarray     # (N, L, R) amplitudes of harmonics of the period-1 fundamental
    contact: np.ndarray | None = None
    poincare: list | None = None   # per point: (n_sections, 2L) Poincare samples after the transient
    final_state: np.ndarray | None = None
    coefficients: np.ndarray | None = None   # (N, L, 2R+1) of period-1 points (NaN otherwise)
    meta: dict = field(default_factory=dict)
    transient: np.ndarray | None = None      # (N,) periods integrated before the map (adaptive transient)

    _ARRAYS = ("Lambda", "rms", "mean", "period", "amplitudes", "contact", "final_state", "coefficients",
               "transient")

    def __repr__(self) -> str:
        lam = np.asarray(self.Lambda)
        rng = f"{float(lam.min()):.6g}..{float(lam.max()):.6g}" if lam.size else "empty"
        periods = sorted({int(p) for p in np.asarray(self.period).ravel()})
        return (f"SweepResult({self.direction}, {lam.size} points, Lambda {rng}, "
                f"n_mesh={np.shape(self.rms)[1] if np.ndim(self.rms) == 2 else '?'}, periods {periods})")

    def save(self, path) -> None:
        """Arrays to ``path.npz`` (deterministic bytes), direction and status to ``path.json``."""
        # elapsed_s is how long this run took, not what it found: the study's timing.json has it
        meta = {"direction": self.direction,
                "meta": {k: v for k, v in self.meta.items() if k not in ("options", "elapsed_s")}}
        _save_pair(path, {k: getattr(self, k) for k in self._ARRAYS}, meta)

    @classmethod
    def load(cls, path) -> "SweepResult":
        arrays, meta = _load_pair(path)
        return cls(direction=meta["direction"], meta=meta.get("meta", {}), **arrays)

    def table(self) -> dict:
        N, L = self.rms.shape
        cols = {"Lambda": np.asarray(self.Lambda)}
        for i in range(L):
            cols[f"p{i + 1}_rms"] = self.rms[:, i]
        for i in range(L):
            cols[f"p{i + 1}_mean"] = self.mean[:, i]
        cols["period"] = np.asarray(self.period, dtype=int)
        if self.contact is not None:
            cols["contact"] = np.array([CONTACT_LABELS[int(c)] for c in np.max(self.contact, axis=1)])
        for i in range(L):
            for r in range(self.amplitudes.shape[2]):
                cols[f"p{i + 1}_A{r + 1}"] = self.amplitudes[:, i, r]
        if self.transient is not None:
            cols["transient_periods"] = np.asarray(self.transient, dtype=int)
        return cols

    def to_pandas(self):
        """The columns of :meth:`table` as a pandas DataFrame (needs pandas)."""
        return _data_frame(self.table(), "SweepResult")


def _data_frame(cols: dict, owner: str):
    """A pandas DataFrame of a result's table; pandas is optional, so it is imported only here."""
    try:
        import pandas as pd
    except ImportError:
        raise ImportError(f"{owner}.to_pandas() needs pandas (pip install pandas); "
                          f"{owner}.table() gives the same columns as NumPy arrays") from None
    return pd.DataFrame(cols)
