"""The ``[maps]`` section of a multi-case study (what its design-map figures show).

Heat maps of summary columns (peak rms, unstable-band width) over two case axes, and the
stability chart: for each value of one axis, how many stable period-1 solutions exist at each
Lambda (0: none, the parametric-resonance tongues; 2+: coexisting solutions, between jumps).
"""
from __future__ import annotations

from dataclasses import dataclass, field


from gearhbm.errors import ConfigError

MAP_KEYS = ("x", "y", "quantities", "chart", "chart_step", "design", "labels")
DEFAULT_QUANTITIES = ("p1_peak_rms_stable", "p2_peak_rms_stable", "unstable_width")


@dataclass(frozen=True)
class MapsSection:
    """[maps]: which summary columns to map over which two axes, and the stability chart axis."""

    x: str | None = None                 # a case axis (dotted path, e.g. "model.set.kappa")
    y: str | None = None
    quantities: tuple = DEFAULT_QUANTITIES
    chart: str | None = None             # axis of the stability chart (Lambda on the other axis)
    chart_step: float = 0.005            # Lambda resolution of the chart
    design: dict = field(default_factory=dict)   # {axis: value}: the point marked on every map
    labels: dict = field(default_factory=dict)   # {axis: axis label}

    @classmethod
    def from_dict(cls, d: dict, axes: list[str], numeric_columns) -> "MapsSection":
        from gearhbm.study.config import _check_keys, _number, _string, _table
        _check_keys("maps", d, MAP_KEYS)
        out = {}
        for k in ("x", "y", "chart"):
            if k in d:
                out[k] = _string(f"maps.{k}", d[k], tuple(axes))
        if ("x" in out) != ("y" in out):
            raise ConfigError("maps.y" if "x" in out else "maps.x", None, "both x and y (the two heat-map axes)")
        if "quantities" in d:
            q = d["quantities"]
            if not isinstance(q, list) or not q:
                raise ConfigError("maps.quantities", q, f"a non-empty list from {', '.join(numeric_columns)}")
            out["quantities"] = tuple(_string("maps.quantities", v, tuple(numeric_columns)) for v in q)
        if "chart_step" in d:
            out["chart_step"] = _number("maps.chart_step", d["chart_step"], gt=0)
        for k in ("design", "labels"):
            t = _table(f"maps.{k}", d.get(k, {}))
            for a, v in t.items():
                _string(f"maps.{k} key", a, tuple(axes))
                _number(f"maps.design.{a}", v) if k == "design" else _string(f"maps.labels.{a}", v)
            out[k] = dict(t)
        return cls(**out)

    def to_dict(self) -> dict:
        d = {"quantities": list(self.quantities), "chart_step": self.chart_step,
             "design": dict(self.design), "labels": dict(self.labels)}
        d.update({k: getattr(self, k) for k in ("x", "y", "chart") if getattr(self, k) is not None})
        return d
