"""The registry: every stage of every study kind, in the order a run takes them.

Adding a stage is one declaration in its own module of this package, listed here, plus its
section of the study schema. ``gearhbm run --only`` takes its choices from :func:`only_choices`.
"""
from __future__ import annotations

from gearhbm.errors import ConfigError
from gearhbm.study.stages import bifurcation, cases, figures, hbm, ni, optimize, subharmonics, verify_ni

REGISTRY = (hbm.STAGE, *ni.STAGES, verify_ni.STAGE, subharmonics.STAGE, *cases.STAGES,
            *bifurcation.STAGES, *optimize.STAGES, *figures.STAGES)


def stages_of(kind: str) -> list:
    """The declared stages of a study kind, in run order."""
    return [s for s in REGISTRY if kind in s.kinds]


def only_choices(kind: str | None = None) -> tuple:
    """The --only choices (of one study kind, or of every kind)."""
    names = [s.only for s in REGISTRY if kind is None or kind in s.kinds]
    return tuple(dict.fromkeys(names))


def plan(cfg, only: str | None = None, draw: bool = True) -> list:
    """The stages a run takes: enabled ones, or with `only` that group plus the figures.

    ``draw=False`` leaves out the stages that only draw.
    """
    kind = cfg.kind
    if only is not None and only not in only_choices(kind):
        raise ConfigError("only", only, f"one of {', '.join(only_choices(kind))} for a study of kind "
                                        f"{kind!r} (or none: run everything)")
    out = []
    for s in stages_of(kind):
        if not s.enabled(cfg):
            continue
        if only is not None and s.only != only and not s.draws and s.on_task is None:
            continue
        if s.draws and not draw:
            continue
        out.append(s)
    if only is not None and not any(s.only == only for s in out):
        raise ConfigError("only", only, f"a stage this study enables ({', '.join(s.only for s in out) or 'none'})")
    return out


def configured(cfg) -> list:
    """Every stage the study enables (records of any other stage are stale)."""
    return [s for s in stages_of(cfg.kind) if s.enabled(cfg)]
