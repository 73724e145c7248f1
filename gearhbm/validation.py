"""Type tests of user-given values, shared by the option and study-file checks (bool is not a number)."""
from __future__ import annotations

import numpy as np


def is_int(v) -> bool:
    """A Python or NumPy integer, not a bool."""
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def is_number(v) -> bool:
    """A Python int or float, not a bool (what TOML gives for a number)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)
