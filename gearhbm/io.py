"""Atomic file writes, hashing and CSV tables.

Every result file is written to a temporary file in the same folder and renamed into place, so an
interrupted run never leaves a half-written file behind.
"""
from __future__ import annotations

import csv
import hashlib
import io as _io
import json
import os
import tempfile
from pathlib import Path

import numpy as np


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; results are meant to be shared
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path, obj) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False, default=_default) + "\n")


def _default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    return str(o)


def _fmt(v):
    if isinstance(v, (float, np.floating)):
        return "nan" if np.isnan(v) else repr(float(np.float64(f"{v:.12g}")))
    if isinstance(v, (np.integer,)):
        return str(int(v))
    return str(v)


def table_to_csv(columns: dict) -> str:
    """Dict of equal-length columns to CSV text (12 significant digits: stable across reruns)."""
    names = list(columns)
    n = len(next(iter(columns.values()))) if columns else 0
    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    for i in range(n):
        w.writerow([_fmt(columns[k][i]) for k in names])
    return buf.getvalue()


def write_csv(path, columns: dict) -> None:
    atomic_write_text(path, table_to_csv(columns))


def write_rows_csv(path, rows: list[dict], header: list[str] | None = None) -> None:
    header = header or (list(rows[0]) if rows else [])
    cols = {h: [r.get(h, "") for r in rows] for h in header}
    if not rows:
        atomic_write_text(path, ",".join(header) + "\n")
    else:
        write_csv(path, cols)


def read_csv(path) -> dict:
    """CSV to dict of columns (numbers as float arrays where every entry parses)."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        return {}
    header, body = rows[0], rows[1:]
    out = {}
    for j, h in enumerate(header):
        vals = [r[j] for r in body]
        try:
            out[h] = np.array([float(v) for v in vals])
        except ValueError:
            out[h] = np.array(vals, dtype=object)
    return out


def sha256_file(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def sha256_text(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def npz_bytes(arrays: dict) -> bytes:
    """An .npz archive (readable by numpy.load) with fixed timestamps, so that the same arrays
    always give the same bytes and the manifest hash only changes when the numbers do."""
    import zipfile
    buf = _io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, arr in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            a = _io.BytesIO()
            np.lib.format.write_array(a, np.asanyarray(arr), allow_pickle=False)
            zf.writestr(info, a.getvalue())
    return buf.getvalue()
