"""The [hbm] section of a study file: the harmonic-balance discretization, period-one or
multi-frequency (``method``), declared once (``gearhbm.study.schema``)."""
from __future__ import annotations

import numpy as np

from gearhbm import validation as v
from gearhbm.errors import ArgumentError, ConfigError
from gearhbm.numerics.hbm import AFT_RULES, check_aft
from gearhbm.results.records import RMS_ORDERS
from gearhbm.study import resources as res
from gearhbm.study.schema import Key, in_section, keys_to_dict, parse_keys, section

HB_METHODS = ("period_one", "multi_frequency")
TRUNCATIONS = ("box", "diamond")
MAX_BASE_HARMONICS = 40            # per base of multi-frequency HB (the basis grows like prod(2 R_j + 1))
MAX_TORUS_POINTS = 2 ** 16         # torus-grid samples, prod(Q_j)


def _harmonics(name, value, values):
    """R: an integer, or (multi-frequency HB) one integer per base frequency."""
    if isinstance(value, (list, tuple)):
        if not 1 <= len(value) <= 3:
            raise ConfigError(name, value, "an integer, or a list of 1 to 3 integers (one R per base frequency)")
        return tuple(v.integer(name, r, ge=1, le=MAX_BASE_HARMONICS) for r in value)
    return res.harmonics_key(name, v.integer(name, value, ge=1))


def _time_points(name, value, values):
    """Q >= 2R + 1, an integer or (multi-frequency HB) one per base frequency."""
    R = values["harmonics"]
    if isinstance(value, (list, tuple)) or isinstance(R, tuple):
        Rs = R if isinstance(R, tuple) else (R,)
        Qs = tuple(value) if isinstance(value, (list, tuple)) else (value,) * len(Rs)
        if len(Qs) != len(Rs):
            raise ConfigError(name, value, f"{len(Rs)} integers, one per entry of hbm.harmonics")
        out = tuple(v.integer(name, q, ge=2 * r + 1) for q, r in zip(Qs, Rs))
        if int(np.prod(out)) > MAX_TORUS_POINTS:
            raise ConfigError(name, value, f"a torus grid of at most {MAX_TORUS_POINTS} samples (prod Q_j)")
        return out
    q = v.integer(name, value, ge=2 * R + 1)
    return res.time_points_key(name, q, R)


def _mesh_ratios(name, value, values):
    if value is None:
        return None
    if not isinstance(value, (list, tuple)) or not value:
        raise ConfigError(name, value, "a list of mesh frequency ratios n_l (numbers > 0, n_1 = 1)")
    return tuple(v.number(name, r, gt=0) for r in value)


@section("hbm", (
    Key("harmonics", "integer", 3, "R, harmonics of the fundamental w0 = Lambda / (q m), with n = p/q. It must "
        "also be >= J q m to carry J force harmonics. With `method = \"multi_frequency\"`: R_j per base "
        "frequency, a list such as `[6, 6]` (an integer applies to every base)", parse=_harmonics,
        valid_doc=f"1..{res.MAX_HARMONICS} (memory); per base 1..{MAX_BASE_HARMONICS}",
        type_doc="integer, or list (multi-frequency)",
        json={"oneOf": [{"type": "integer", "minimum": 1}, {"type": "array", "items": {"type": "integer"}}]}),
    Key("time_points", "integer", 512, "Q, AFT samples per period. The sampled dead zone has harmonics of "
        'every order: with `aft = "sampled"` the Fig. 2 case needs Q >= 512 at R = 3 (Q = 256 gives a zig-zag '
        'of folds at the lower mode-1 fold); with `aft = "resolved"` Q = 128 is as accurate. With '
        '`method = "multi_frequency"`: Q_j per base (default 4 R_j), the torus grid has prod Q_j samples',
        parse=_time_points, valid_doc=">= 2R+1 (memory)", type_doc="integer, or list (multi-frequency)",
        json={"oneOf": [{"type": "integer", "minimum": 3}, {"type": "array", "items": {"type": "integer"}}]}),
    Key("smoothing", "number", 0.0, "eps of the smoothed dead zone. 0 is the exact dead zone", ge=0),
    Key("rms_harmonics", "integer", 3, "N in the paper's rms, p_rms = sqrt(sum_{r=1}^N A_r^2): p{l}_rms sums "
        "the first N harmonics of mesh l's own frequency n_l Lambda (see `rms_orders`); harmonics beyond R "
        "are not in the basis", ge=1, le=res.MAX_HARMONICS),
    Key("rms_orders", "string", "mesh", '`"mesh"`: p{l}_rms at the orders of mesh l (harmonics of n_l Lambda, '
        "and on a period-m motion their 1/m subharmonics; a shaft twist: every order up to N Lambda). "
        '`"fundamental"`: harmonics of the fundamental Lambda / q whatever the mesh, the paper\'s rule as '
        "printed (its Fig. 10 with n = 2). The two agree when every n_l = 1", choices=RMS_ORDERS,
        omit_default=True),
    Key("period_multiple", "integer", 1, "m: 1 for period-one motions, 2 for period-two, ... The excitation "
        "frequency Lambda is harmonic m of w0, so m <= R", ge=1, le=lambda d: min(d["harmonics"]) if isinstance(d["harmonics"], tuple) else d["harmonics"],
        valid_doc="1..R"),
    Key("aft", "string", "sampled", 'the AFT quadrature. `"sampled"`: the trapezoid rule on the Q samples. '
        '`"resolved"` (exact dead zone only): plus the crossing correction of `gearhbm.numerics.crossing`, which '
        "integrates the clearance exactly on the intervals where the sampled orbit crosses +-b; the residual "
        "becomes smooth (no staircase of short folds near grazing, see the Fig. 2 README) and Q = 128 gives "
        'about what `"sampled"` gives at Q = 512 (a Jacobian costs 28 us against 38 us)',
        choices=AFT_RULES, omit_default=True),
    Key("method", "string", "period_one", '`"period_one"`: HB on the common fundamental of every mesh '
        '(periodic motions). `"multi_frequency"`: HB on one base frequency per distinct mesh frequency '
        "(quasi-periodic motions, incommensurate or large-denominator mesh ratios; "
        "`gearhbm.numerics.multi_frequency`), continued in Lambda or, at a fixed `continuation.Lambda`, in "
        "`damping_scale`, `load_scale`, `kappa`, `backlash` or `phase` (no [ni] then)", choices=HB_METHODS, omit_default=True),
    Key("truncation", "string", "box", 'multi-frequency basis: `"box"` abs(k_j) <= R_j, `"diamond"` '
        "sum abs(k_j) / R_j <= 1", choices=TRUNCATIONS, omit_default=True),
    Key("mesh_ratios", "list", None, "multi-frequency HB only: the mesh frequency ratios n_l as numbers "
        "(e.g. `[1, 1.4142135623730951]` for an irrational ratio), replacing the model's rational ones",
        parse=_mesh_ratios, type_doc="list of numbers > 0", default_doc="the model's"),
    Key("locked_harmonics", "integer", 0, "multi-frequency HB with commensurate mesh frequencies (a common "
        "period of at most 64 mesh-1 cycles) only: R of period-one HB on their common fundamental, solved "
        "at the NI sweep points where the motion is phase-locked (NI periodic) and the torus solve has no "
        "solution (`gearhbm.numerics.phase_locked`; column `hb_locked`). It needs harmonics of both meshes: "
        "9 x 37 = 333 holds nine of mesh 2 at 37/23. 0: off", ge=0, le=res.MAX_HARMONICS, omit_default=True),
    Key("locked_time_points", "integer", 0, "Q of that period-one HB (>= 2 R + 1); 0: 4 R", ge=0,
        omit_default=True)))
class HbmSection:
    """[hbm]: the harmonic-balance discretization."""

    @classmethod
    def from_dict(cls, d: dict) -> "HbmSection":
        values = parse_keys("hbm", cls.FIELDS, d)
        try:
            check_aft(values["aft"], values["smoothing"])
        except ArgumentError as err:
            raise in_section(err, "hbm", ("aft",)) from None
        if values["method"] == "multi_frequency":
            _check_multi_frequency(values, d)
        else:
            for key in ("harmonics", "time_points"):
                if isinstance(values[key], tuple):
                    raise ConfigError(f"hbm.{key}", d[key], 'an integer (a list needs method = "multi_frequency")')
            for key in ("truncation", "mesh_ratios", "locked_harmonics", "locked_time_points"):
                if key in d:
                    raise ConfigError(f"hbm.{key}", d[key], 'absent unless method = "multi_frequency"')
        return cls(**values)

    @property
    def multi_frequency(self) -> bool:
        return self.method == "multi_frequency"

    def base_harmonics(self, d: int) -> tuple:
        """R_j for `d` base frequencies (an integer R applies to every base)."""
        return self.harmonics if isinstance(self.harmonics, tuple) else (self.harmonics,) * d

    def base_time_points(self, d: int) -> tuple:
        """Q_j for `d` base frequencies."""
        return self.time_points if isinstance(self.time_points, tuple) else (self.time_points,) * d

    def to_dict(self) -> dict:
        # aft is left out at its default, so the config hashes of older studies stay the same.
        return keys_to_dict(self.FIELDS, self)


def _check_multi_frequency(values: dict, d: dict) -> None:
    """Multi-frequency HB: period-one motions only, sampled AFT; Q_j defaults to 4 R_j."""
    if values["period_multiple"] != 1:
        raise ConfigError("hbm.period_multiple", values["period_multiple"], '1 with method = "multi_frequency"')
    if values["aft"] != "sampled":
        raise ConfigError("hbm.aft", values["aft"], '"sampled" with method = "multi_frequency"')
    if values["rms_orders"] != "mesh":
        raise ConfigError("hbm.rms_orders", values["rms_orders"], '"mesh" with method = "multi_frequency" '
                          "(its rms is at the orders of each base frequency)")
    R_lock, Q_lock = values["locked_harmonics"], values["locked_time_points"]
    if Q_lock and not R_lock:
        raise ConfigError("hbm.locked_time_points", Q_lock, "absent (or 0) unless hbm.locked_harmonics is set")
    if R_lock and Q_lock and Q_lock < 2 * R_lock + 1:
        raise ConfigError("hbm.locked_time_points", Q_lock, f">= 2 locked_harmonics + 1 = {2 * R_lock + 1}")
    if "time_points" not in d:
        R = values["harmonics"]
        values["time_points"] = tuple(4 * r for r in R) if isinstance(R, tuple) else 4 * R
