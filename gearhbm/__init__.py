"""gearhbm: nonlinear dynamics of multi-mesh gear trains by harmonic balance (CasADi).

Everything a user needs is importable from here::

    from gearhbm import Study, HarmonicBalance, continuation, load_parameter_set, GearTrainModel

The names are loaded on first use, so ``import gearhbm`` stays light (no CasADi until a solver
or a model is asked for).
"""
from gearhbm.version import __version__

# public name -> module that defines it (loaded lazily by __getattr__)
_EXPORTS = {
    "GearHBMError": "gearhbm.errors",
    "ArgumentError": "gearhbm.errors",
    "ConfigError": "gearhbm.errors",
    "ConvergenceError": "gearhbm.errors",
    "ContinuationError": "gearhbm.errors",
    "Status": "gearhbm.results.status",
    "ModelParams": "gearhbm.model.params",
    "GearData": "gearhbm.model.gears",
    "GearTrain": "gearhbm.model.train",
    "Gear": "gearhbm.model.train",
    "Shaft": "gearhbm.model.train",
    "Mesh": "gearhbm.model.train",
    "gear_train": "gearhbm.model.parameter_sets",
    "load_parameter_set": "gearhbm.model.parameter_sets",
    "GearTrainModel": "gearhbm.model.equations",
    "ParameterLayout": "gearhbm.model.equations",
    "Branch": "gearhbm.results.records",
    "SweepResult": "gearhbm.results.records",
    "HarmonicBalance": "gearhbm.numerics.hbm",
    "MultiFrequencyHB": "gearhbm.numerics.multi_frequency",
    "continuation": "gearhbm.numerics.continuation",
    "ContinuationOptions": "gearhbm.numerics.continuation",
    "FloquetOptions": "gearhbm.numerics.floquet",
    "sweep": "gearhbm.numerics.integrate",
    "steady_state": "gearhbm.numerics.integrate",
    "IntegrationOptions": "gearhbm.numerics.integrate",
    "Study": "gearhbm.study.api",
    "StudyResults": "gearhbm.study.api",
    "StudyError": "gearhbm.study.manifest",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'gearhbm' has no attribute {name!r}")
    import importlib
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value            # later look-ups skip __getattr__
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
