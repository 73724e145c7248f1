"""The ``[maps]`` section of a multi-case study (what its design-map figures show).

Heat maps of summary columns (peak rms, unstable-band width) over two case axes, and the
stability chart: for each value of one axis, how many stable period-1 solutions exist at each
Lambda (0: none, the parametric-resonance tongues; 2+: coexisting solutions, between jumps).
"""
from __future__ import annotations

from gearhbm.validation import check_keys, number, string, table
from gearhbm.errors import ConfigError
from gearhbm.study.schema import Key, section

DEFAULT_QUANTITIES = ("p1_peak_rms_stable", "p2_peak_rms_stable", "unstable_width")
# The declaration (docs and JSON Schema); the axes are checked against the cases at load time.
FIELDS = (
    Key("x", "string", None, "a case axis (dotted key as in `[grid]`): with `y`, one heat map per quantity, "
        "`figures/map_<quantity>.png` (one cell per case, colour bar, grey where a case failed)",
        default_doc="none", valid_doc="a case axis"),
    Key("y", "string", None, "the other heat-map axis", default_doc="none", valid_doc="a case axis"),
    Key("quantities", "list", DEFAULT_QUANTITIES, "numeric summary columns to map",
        valid_doc="summary columns", json={"type": "array", "items": {"type": "string"}, "minItems": 1}),
    Key("chart", "string", None, "a case axis: the stability chart `figures/stability_chart.png`, the number of "
        "stable period-1 solutions (none / one / two or more) over (Lambda, axis). Cases whose other axes are "
        "not at the `design` values (or their first values) are left out", default_doc="none",
        valid_doc="a case axis"),
    Key("chart_step", "number", 0.005, "Lambda resolution of the chart", gt=0),
    Key("design", "table", {}, '`{ "axis" = value }`: the design marked on every map (a star; a dotted line on '
        "the chart)", json={"type": "object", "additionalProperties": {"type": "number"}}),
    Key("labels", "table", {}, '`{ "axis" = "text" }`: axis labels (default: the symbol, e.g. kappa, and the key)',
        json={"type": "object", "additionalProperties": {"type": "string"}}))
MAP_KEYS = tuple(k.name for k in FIELDS)


@section("maps", FIELDS)
class MapsSection:
    """[maps]: which summary columns to map over which two axes, and the stability chart axis."""

    @classmethod
    def from_dict(cls, d: dict, axes: list[str], numeric_columns) -> "MapsSection":
        check_keys("maps", d, MAP_KEYS)
        out = {}
        for k in ("x", "y", "chart"):
            if k in d:
                out[k] = string(f"maps.{k}", d[k], tuple(axes))
        if ("x" in out) != ("y" in out):
            raise ConfigError("maps.y" if "x" in out else "maps.x", None, "both x and y (the two heat-map axes)")
        if "quantities" in d:
            q = d["quantities"]
            if not isinstance(q, list) or not q:
                raise ConfigError("maps.quantities", q, f"a non-empty list from {', '.join(numeric_columns)}")
            out["quantities"] = tuple(string("maps.quantities", v, tuple(numeric_columns)) for v in q)
        if "chart_step" in d:
            out["chart_step"] = number("maps.chart_step", d["chart_step"], gt=0)
        for k in ("design", "labels"):
            t = table(f"maps.{k}", d.get(k, {}))
            for a, v in t.items():
                string(f"maps.{k} key", a, tuple(axes))
                number(f"maps.design.{a}", v) if k == "design" else string(f"maps.labels.{a}", v)
            out[k] = dict(t)
        return cls(**out)

    def to_dict(self) -> dict:
        d = {"quantities": list(self.quantities), "chart_step": self.chart_step,
             "design": dict(self.design), "labels": dict(self.labels)}
        d.update({k: getattr(self, k) for k in ("x", "y", "chart") if getattr(self, k) is not None})
        return d
