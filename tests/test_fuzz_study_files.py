"""Generated bad study files: each is refused by ``gearhbm check`` in one line naming a field, exit 2.

Wrong types, out-of-range and oversized values, unknown keys and broken encodings are written into
copies of one small valid study; every one must exit 2 with exactly one stderr line, name a field
of the schema (or the file), write nothing into the folder and print no traceback.
"""
from __future__ import annotations

import contextlib
import io
import random

import pytest

from gearhbm.cli import main
from gearhbm.study.reference import json_schema

BASE = {
    "model": {"stiffness": "[[1.0, 0.3053], [0.6106, 3.4045]]", "damping": "[[0.0537, 0.0164], [0.0328, 0.1827]]",
              "force": "[0.0463, 0.1863]", "backlash": "[1.0, 1.0]", "mesh1_stiffness": "[[0.3, 0.0]]",
              "mesh2_stiffness": "[[0.3, 0.0]]"},
    "hbm": {"harmonics": "3", "time_points": "128", "aft": '"resolved"'},
    "continuation": {"start": "1.0", "stop": "1.4"},
    "figures": {"enabled": "false"},
}
# Keys whose values are replaced (section, key) and the bad values tried (TOML text).
TARGETS = [("hbm", k) for k in ("harmonics", "time_points", "smoothing", "rms_harmonics", "period_multiple", "aft")] + \
    [("continuation", k) for k in ("start", "stop", "parameter", "ds", "ds_min", "ds_max", "max_steps", "tol",
                                   "max_newton", "max_angle", "corrector")] + \
    [("stability", k) for k in ("steps", "method", "max_num_steps", "threads", "rtol")] + \
    [("ni", k) for k in ("step", "samples_per_period", "transient_periods", "record_periods", "harmonics",
                         "max_steps", "max_period")] + \
    [("figures", k) for k in ("dpi", "format", "kinds", "names")] + \
    [("model", k) for k in ("backlash", "damping", "stiffness", "mesh1_stiffness", "mesh_ratio")]
BAD = ["-1", "0", "1e300", "-1e300", "9223372036854775807", "1000000000000", '"three"', "true", "[1, 2]",
       "{a = 1}", "nan", "inf", "1e-300"]
# Values each target accepts, so only the bad ones are kept for the fuzz (a value valid for a key is skipped).
ACCEPTED = {("hbm", "smoothing", "0"), ("continuation", "start", "0"), ("continuation", "start", "-1"),
            ("stability", "threads", "0"), ("ni", "transient_periods", "0"), ("continuation", "stop", "1e-300"),
            ("continuation", "max_angle", "1e-300"), ("ni", "step", "1e300")}


def _text(sections: dict, extra: str = "") -> str:
    out = []
    for name, keys in sections.items():
        out.append(f"[{name}]")
        out += [f"{k} = {v}" for k, v in keys.items()]
    return "\n".join(out) + "\n" + extra


def _variants():
    rng = random.Random(15)
    out = []
    for section, key in TARGETS:
        for bad in rng.sample(BAD, 4):
            if (section, key, bad) in ACCEPTED:
                continue
            sections = {s: dict(k) for s, k in BASE.items()}
            sections.setdefault(section, {})[key] = bad
            out.append((f"{section}.{key}={bad}", _text(sections).encode()))
    for section in ("hbm", "continuation", "stability", "model", "figures", "ni"):
        sections = {s: dict(k) for s, k in BASE.items()}
        sections.setdefault(section, {})["frobnicate"] = "1"
        out.append((f"{section}.unknown", _text(sections).encode()))
    good = _text(BASE)
    out += [("utf16", good.encode("utf-16")), ("utf16-le", good.encode("utf-16-le")), ("latin1",
            (good + "# caf\xe9\n").encode("latin-1")), ("binary", bytes(range(256)) * 8),
            ("nul", good.encode() + b"\x00"), ("not toml", b"[hbm\nharmonics = \n"),
            ("empty", b""), ("deep list", good.replace("force     =", "force =").encode()
                                 + b"[verification]\nharmonics = " + b"[" * 2000 + b"]" * 2000 + b"\n"),
            ("section not a table", b"hbm = 3\n" + _text({k: v for k, v in BASE.items() if k != "hbm"}).encode()),
            ("unknown section", good.encode() + b"[frobnicate]\na = 1\n"),
            ("huge stiffness list", _text(BASE).replace("mesh1_stiffness = [[0.3, 0.0]]", "mesh1_stiffness = ["
                                                          + ", ".join(["[0.0001, 0.0]"] * 3000) + "]").encode()),
            ("kappa range", _text({**BASE, "continuation": {"parameter": '"kappa"', "start": "0.1", "stop": "1.5",
                                                          "Lambda": "1.2"}}).encode()),
            ("b1 range", _text({**BASE, "continuation": {"parameter": '"b1"', "start": "-1", "stop": "1.5",
                                                       "Lambda": "1.2"}}).encode()),
            ("cases A a", (good + '[[cases]]\nname = "A"\n[[cases]]\nname = "a"\n').encode()),
            ("figure names", good.replace("enabled = false", 'enabled = false\nnames = {rms = "x", mean = "x"}').encode()),
            ("subharmonics size", (good + "[subharmonics]\ntime_points = 1000000000\n").encode()),
            ("verification size", (good + "[ni]\n[verification]\nharmonics = 200\ntime_points = 100000000\n").encode())]
    return out


VARIANTS = _variants()


def _field_names() -> set:
    """Every dotted field of the JSON Schema (section.key, and nested tables)."""
    names = set()

    def walk(prefix, node):
        for k, sub in node.get("properties", {}).items():
            name = f"{prefix}.{k}" if prefix else k
            names.add(name)
            walk(name, sub)
    walk("", json_schema())
    return names


FIELDS = _field_names()


def _named_field(line: str) -> str:
    body = line.split("error: ", 1)[1]
    return body.split(" = ", 1)[0].split(" ", 1)[0]


def test_enough_variants():
    assert len(VARIANTS) >= 100


@pytest.mark.parametrize("label,data", VARIANTS, ids=[v[0] for v in VARIANTS])
def test_bad_study_file_refused_in_one_line(tmp_path, label, data):
    (tmp_path / "study.toml").write_bytes(data)
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        rc = main(["check", str(tmp_path)])
    lines = err.getvalue().strip().splitlines()
    assert rc == 2, (label, out.getvalue(), err.getvalue())
    assert len(lines) == 1 and "Traceback" not in err.getvalue(), lines
    field = _named_field(lines[0])
    root = field.split("[")[0].split(".")[0]
    unknown = "expected a section " in lines[0] or "expected a key of " in lines[0]   # names the key it refuses
    assert field.endswith("study.toml") or field in FIELDS or root in FIELDS or unknown, (label, lines[0])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.toml"]
