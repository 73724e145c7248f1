"""The registry: every stage of every study kind, in the order a run takes them.

Each module of this package declares its stages in a ``STAGES`` tuple; the registry collects
them, so adding a stage is one module (plus its section of the study schema). The run order
follows ``after`` (a stage comes after the stages it names, ties in the order found), and the
stages that only draw come last. ``gearhbm run --only`` takes its choices from
:func:`only_choices`.
"""
from __future__ import annotations

import importlib
import pkgutil

from gearhbm.errors import ConfigError
from gearhbm.study import stages as package

HELPERS = ("base", "percase", "registry")         # modules of the package that declare no stage


def _collect() -> list:
    found = []
    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda m: m.name):
        if info.name not in HELPERS:
            found += list(importlib.import_module(f"{package.__name__}.{info.name}").STAGES)
    return found


def _ordered(found: list) -> tuple:
    """Stages in run order: computing ones by `after`, then the ones that only draw."""
    return tuple(_topological([s for s in found if not s.draws]) + _topological([s for s in found if s.draws]))


def _topological(items: list) -> list:
    """A stage after every stage of its kinds that it names in `after`; ties keep their order."""
    out, pending = [], list(items)
    while pending:
        for s in pending:
            waiting = {t.name for t in pending if t is not s and set(s.kinds) & set(t.kinds)}
            if not set(s.after) & waiting:
                out.append(s)
                pending.remove(s)
                break
        else:
            raise RuntimeError(f"stages with circular 'after': {[s.name for s in pending]}")
    return out


REGISTRY = _ordered(_collect())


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
