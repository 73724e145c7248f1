"""Named, cited parameter sets: ``load_parameter_set(name, convention=...)`` (two-mesh GearData)
and ``gear_train(name)`` (topologies, :class:`~gearhbm.model.train.GearTrain`)."""
from __future__ import annotations

import difflib

from gearhbm.errors import ConfigError
from . import al_shyyab_kahraman_2005, trains

_SETS = {"al-shyyab-kahraman-2005": al_shyyab_kahraman_2005}


def available() -> list[str]:
    return sorted(_SETS)


def canonical_name(name: str) -> str:
    """The registry key of a preset name (case, '_' and ' ' folded; known aliases)."""
    key = str(name).lower().replace("_", "-").replace(" ", "-")
    aliases = {"alshyyabkahraman2005": "al-shyyab-kahraman-2005"}
    return aliases.get(key.replace("-", ""), key)


def describe(name: str) -> str:
    """The first line of a preset's docstring (its citation)."""
    doc = (_SETS[canonical_name(name)].__doc__ or "").strip().splitlines()
    return doc[0] if doc else ""


def gear_data(name: str, **overrides):
    key = canonical_name(name)
    if key not in _SETS:
        best = difflib.get_close_matches(key, _SETS, n=2)
        raise ConfigError("model.preset", name, f"one of {available()}" + (f" (did you mean {best[0]!r}?)" if best else ""))
    return _SETS[key].get_gear_data(**overrides)


def load_parameter_set(name: str, convention: str = "paper", omega_c: float | None = None, **overrides):
    """Dimensionless ModelParams of a named gear train."""
    return gear_data(name, **overrides).to_model(convention=convention, omega_c=omega_c)


def available_trains() -> list[str]:
    """Names of the preset gear-train topologies."""
    return sorted(trains.TRAINS)


def gear_train(name: str, **changes):
    """The named preset :class:`~gearhbm.model.train.GearTrain` (``changes`` replace its fields)."""
    key = canonical_name(name)
    if key not in trains.TRAINS:
        best = difflib.get_close_matches(key, trains.TRAINS, n=1)
        raise ConfigError("train.preset", name, f"one of {available_trains()}"
                          + (f" (did you mean {best[0]!r}?)" if best else ""))
    return trains.TRAINS[key](**changes)
