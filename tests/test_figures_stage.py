"""The period-2 figure is drawn by the figures stage from stored tables, the same as from Branches.

The subharmonics stage writes tables only; :func:`gearhbm.plotting.figure_subharmonic` draws from
``period2_branches.csv`` (split by its ``branch`` column), ``period2_special_points.csv`` (the
period doublings, with their p{k}_rms) and the statuses of ``period2_summary.json`` exactly the
picture it draws from the Branch objects.
"""
from __future__ import annotations

import io
from fnmatch import fnmatchcase
from pathlib import Path

import matplotlib.image as mimage
import numpy as np

from gearhbm import plotting
from gearhbm.io import read_csv, write_csv, write_rows_csv
from gearhbm.plotting import split_branches
from gearhbm.results import period_m
from gearhbm.results.records import Branch, SpecialPoint
from gearhbm.study.config import load_study
from gearhbm.study.stages.registry import stages_of

REPO = Path(__file__).resolve().parents[1]
HARMONICS = 3
XLIM = (1.6, 2.2)


def period_branch(period: int, lo: float, hi: float, status: str, n: int = 25) -> Branch:
    rng = np.random.default_rng(period)
    width = 2 * HARMONICS * period + 1
    x = 0.01 * rng.normal(size=(n, 2 * width))
    x[:, 0] = x[:, width] = 1.0
    pd = SpecialPoint("period_doubling", n // 2, float(np.linspace(lo, hi, n)[n // 2]), x[n // 2],
                      rms=np.zeros(2), multiplier=-1.0)
    return Branch("Lambda", np.linspace(lo, hi, n), x, n_mesh=2, harmonics=HARMONICS * period,
                  period_multiple=period, stable=(np.arange(n) % 10 < 6).astype(int), status=status,
                  special_points=[pd])


def period1_columns(n: int = 30) -> dict:
    lam = np.linspace(1.5, 2.3, n)
    return {"branch": np.zeros(n), "Lambda": lam, "p1_rms": 0.02 + 0.01 * lam, "p2_rms": 0.05 + 0.01 * lam,
            "stable": (lam < 1.8).astype(int)}


def stored_tables(tmp_path, branches):
    """The tables the subharmonics stage writes for `branches`, read back from CSV."""
    tables = [period_m.branch_table(b, branch_id=i, orders=6 * b.period_multiple) for i, b in enumerate(branches)]
    keys = list(dict.fromkeys(k for t in tables for k in t))
    write_csv(tmp_path / "period2_branches.csv",
              {k: np.concatenate([np.asarray(t.get(k, np.full(len(t["branch"]), np.nan))) for t in tables])
               for k in keys})
    rows = []
    for i, b in enumerate(branches):
        for s in b.special_points:
            row = {"branch": i, "period": b.period_multiple, **s.as_row(b.parameter, b.n_mesh)}
            row.update({f"p{k + 1}_rms": v for k, v in enumerate(period_m.period_rms(s.x, 2, b.period_multiple))})
            rows.append(row)
    write_rows_csv(tmp_path / "period2_special_points.csv", rows)
    return read_csv(tmp_path / "period2_branches.csv"), read_csv(tmp_path / "period2_special_points.csv")


def pixels(fig) -> np.ndarray:
    return mimage.imread(io.BytesIO(plotting.figure_bytes(fig, "png", 80)))


def test_period2_figure_from_tables_equals_the_one_from_branches(tmp_path):
    # period 4 stops early inside the window: its cross and the legend entry come from the status
    branches = [period_branch(2, 1.7, 2.05, "completed"), period_branch(4, 1.8, 1.9, "step_too_small")]
    table, special = stored_tables(tmp_path, branches)
    assert [int(t["branch"][0]) for t in split_branches(table)] == [0, 1]
    ni = {"Lambda": np.linspace(1.6, 2.2, 20), "p1_rms": np.linspace(0.02, 0.05, 20),
          "p2_rms": np.linspace(0.05, 0.1, 20), "period": np.array([1] * 5 + [2] * 5 + [4] * 5 + [0] * 5)}
    p1 = period1_columns()
    kw = dict(sweeps=[ni], xlim=XLIM)
    from_branches = plotting.figure_subharmonic(p1, branches, **kw)
    from_tables = plotting.figure_subharmonic(p1, table, period_special=special,
                                              statuses={0: "completed", 1: "step_too_small"}, **kw)
    labels = [t.get_text() for lg in from_tables.legends for t in lg.get_texts()]
    assert "branch ended early" in labels and "HBM period 4" in labels
    # the same figure: the tables hold the branches' values to the last digits, which may only
    # move the antialiasing of a line by a level (axes at fractions of a pixel)
    np.testing.assert_allclose(pixels(from_tables), pixels(from_branches), rtol=0, atol=1.5 / 255)
    # without the statuses the cross of period 4 is missing: the statuses are what draws it
    assert not np.allclose(pixels(plotting.figure_subharmonic(p1, table, period_special=special, **kw)),
                           pixels(from_branches), rtol=0, atol=1.5 / 255)


def test_subharmonics_stage_declares_no_figure_and_figures_stage_reads_its_tables():
    cfg = load_study(REPO / "studies" / "fig02_frequency_response")
    stages = {s.name: s for s in stages_of("single")}
    sub, figs = stages["subharmonics"], stages["figures"]
    assert sub.enabled(cfg) and not sub.draws
    assert not [p for p in sub.outputs(cfg) if p.startswith("figures/")]
    names, endings = figs.reads
    assert "subharmonics" in names and ".csv" in endings
    assert "subharmonics" in figs.after
    assert any(fnmatchcase(f"figures/{cfg.subharmonics.figure}", p) for p in figs.outputs(cfg))
