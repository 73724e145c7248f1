"""Exceptions raised by gearhbm.

Every error a user can cause names the field at fault and the valid range, so a
study file can be fixed without reading a traceback.
"""


class GearHBMError(Exception):
    """Base class of every gearhbm error."""


class ArgumentError(GearHBMError, ValueError):
    """An argument of a library call is of the wrong type or out of range; names that argument."""

    def __init__(self, field: str, value, valid: str):
        self.field, self.value, self.valid = field, value, valid
        super().__init__(f"{field} = {value!r} is not valid: expected {valid}")

    def prefixed(self, prefix: str) -> "ConfigError":
        """The same error as a study-file error of section ``prefix`` (``ds`` -> ``continuation.ds``)."""
        return ConfigError(f"{prefix}.{self.field}" if prefix else self.field, self.value, self.valid)


class ConfigError(ArgumentError):
    """A study-file entry is missing, of the wrong type or out of range (field = section.key)."""


class ConvergenceError(GearHBMError, RuntimeError):
    """A corrector or integrator did not reach its tolerance."""


class ContinuationError(GearHBMError, RuntimeError):
    """A branch could not be started or continued, or was refused; ``.branch`` holds what was
    traced when there is something to keep (else None)."""

    def __init__(self, message: str, branch=None):
        super().__init__(message)
        self.branch = branch
