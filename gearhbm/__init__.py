"""gearhbm: nonlinear dynamics of multi-mesh gear trains by harmonic balance (CasADi)."""
__version__ = "0.1.0"

from .errors import ConfigError, ContinuationError, ConvergenceError, GearHBMError
from .params import ModelParams
from .gears import GearData
from .parameter_sets import load_parameter_set
from .model import GearTrainModel, ParameterLayout
