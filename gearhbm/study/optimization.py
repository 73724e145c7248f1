"""``gearhbm optimize``: an optimization study run by the study runner (an alias of ``gearhbm run``)."""
from __future__ import annotations

import json

from gearhbm.study.runner import run_study


def run_optimization(directory, force: bool = False, progress: bool = True) -> dict:
    """Run an optimization study folder through the study runner; returns its manifest."""
    return run_study(directory, force=force, progress=progress, on_failure="raise")


def cli_optimize(directory, force: bool = False, quiet: bool = False) -> int:
    """What ``gearhbm optimize DIR`` runs (the same as ``gearhbm run DIR``); returns the exit code."""
    m = run_optimization(directory, force=force, progress=not quiet)
    if not quiet:
        print(json.dumps(m["summary"], indent=1, default=str))
    return 0
