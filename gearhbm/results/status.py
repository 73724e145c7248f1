"""How a computation ended: one vocabulary for every result (solutions, branches, sweeps, stages).

``Status`` is a ``str`` enum, so it compares equal to, and is written to JSON and CSV as, the
plain strings that committed results already hold (``"completed"``, ``"max_steps"``, ...).
"""
from __future__ import annotations

from enum import Enum

from gearhbm.errors import ArgumentError


class Status(str, Enum):
    COMPLETED = "completed"          # reached what was asked (the end of the range, convergence)
    SKIPPED = "skipped"              # a study stage that was up to date
    FAILED = "failed"                # an error stopped it; ``message`` says which
    INTERRUPTED = "interrupted"      # Ctrl-C / SIGTERM; what finished is kept
    MAX_STEPS = "max_steps"          # continuation: the step budget ran out before the end
    STEP_TOO_SMALL = "step_too_small"
    CLOSED_LOOP = "closed_loop"      # continuation came back to its start (an isola): complete
    LEFT_RANGE = "left_range"        # continuation turned back past its start
    NOT_CONVERGED = "not_converged"  # a corrector or integrator missed its tolerance
    TIME_LIMIT = "time_limit"
    # A study stage whose branch stopped before the end of its range (the branch's own status,
    # max_steps, step_too_small, left_range or closed_loop, says why): its files are written and
    # a rerun gives the same, but the range is not covered.
    ENDED_EARLY = "ended_early"

    def __str__(self) -> str:
        return self.value

    @property
    def success(self) -> bool:
        """True when the result is complete: nothing was cut short or failed."""
        return self in (Status.COMPLETED, Status.SKIPPED, Status.CLOSED_LOOP)


ON_FAILURE = ("raise", "record")


def check_on_failure(value) -> str:
    """The one failure policy: ``"raise"`` an error, or ``"record"`` it in the result's status."""
    if value not in ON_FAILURE:
        raise ArgumentError("on_failure", value, "one of 'raise', 'record'")
    return value
