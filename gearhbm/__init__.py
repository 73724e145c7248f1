"""gearhbm: nonlinear dynamics of multi-mesh gear trains by harmonic balance (CasADi)."""
__version__ = "0.1.0"

from gearhbm.errors import ConfigError, ContinuationError, ConvergenceError, GearHBMError
from gearhbm.model.params import ModelParams
from gearhbm.model.gears import GearData
from gearhbm.model.parameter_sets import load_parameter_set
from gearhbm.model.equations import GearTrainModel, ParameterLayout
