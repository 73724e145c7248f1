"""Exceptions raised by gearhbm.

Every error a user can cause names the field at fault and the valid range, so a
study file can be fixed without reading a traceback.
"""


class GearHBMError(Exception):
    """Base class of every gearhbm error."""


class ConfigError(GearHBMError, ValueError):
    """A parameter or study-file entry is missing, of the wrong type or out of range."""

    def __init__(self, field: str, value, valid: str):
        self.field, self.value, self.valid = field, value, valid
        super().__init__(f"{field} = {value!r} is not valid: expected {valid}")


class ConvergenceError(GearHBMError, RuntimeError):
    """A corrector or integrator did not reach its tolerance."""


class ContinuationError(GearHBMError, RuntimeError):
    """A branch could not be started or continued."""
