"""What a stage is: one declaration of everything the runner needs to know about it.

A :class:`Stage` says its name (the manifest key; a task stage names its tasks ``case:<name>``,
``chunk:<k>``), the study kinds it belongs to, the stages it runs after and those it needs
finished, the files of earlier stages it reads (their digests enter its hash), the config
sections its hash covers, when it is enabled, the files it may write, and how it runs: in this
process (``run``) or as tasks for the executor (``tasks``).
"""
from __future__ import annotations

import contextlib
import gc
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from gearhbm.io import sha256_text
from gearhbm.results.status import Status

RESULTS, FIGURES = "results", "figures"


@contextlib.contextmanager
def collection_paused(paused: bool = True):
    """Python's cyclic garbage collector off inside the block (when `paused`), as it was after.

    A stage that only draws creates tens of thousands of matplotlib artists, all in reference
    cycles; the collections they trigger scan every one of them again and again (5-15 % of a
    figure's time, and pauses of 0.1 s). The figures are collected after the stage.
    """
    was_enabled = gc.isenabled()
    if paused:
        gc.disable()
    try:
        yield
    finally:
        if paused and was_enabled:
            gc.enable()


@dataclass
class Context:
    """What a stage's ``run`` gets: the config, the folder and the records of this run."""

    cfg: object
    directory: Path
    progress: bool = True
    sub: str = RESULTS                 # results/ of a study, results/case_X/ inside a case
    inputs: dict = field(default_factory=dict)     # {path: sha256} of the files it reads
    stages: dict = field(default_factory=dict)     # this run's stage records
    values: dict = field(default_factory=dict)     # in-memory results, by stage name
    memo: dict = field(default_factory=dict)       # shared by the stages of one run


@dataclass
class Outcome:
    """What a stage's ``run`` returns: its info, the files it wrote and how it ended."""

    info: dict
    outputs: list
    status: Status = Status.COMPLETED
    value: object = None               # the result in memory (Branch, SweepResult, tables, ...)
    timing: dict = field(default_factory=dict)     # wall times of its parts (to timing.json, not hashed)


def always(cfg) -> bool:
    return True


def describe_info(info: dict) -> str:
    """One line of a stage's info for the CLI."""
    parts = []
    if "points" in info:
        parts.append(f"{info['points']} points")
    if info.get("special_points"):
        parts.append(", ".join(f"{n} {k}" for k, n in info["special_points"].items()))
    if "periods" in info:
        parts.append("periods " + ", ".join(f"{k}: {n}" for k, n in info["periods"].items()))
    if "figures" in info:
        parts.append(f"{info['figures']} figures")
    if "branches" in info:
        parts.append(f"{info['branches']} branches of period {info.get('period_multiples')}; "
                     f"{info.get('ni_points_matched', 0)} NI points matched")
    for d in ("up", "down"):
        if isinstance(info.get(d), dict):
            v = info[d]
            diffs = ", ".join(f"{k[:2]} {v[k]:.1e}" for k in v if k.endswith("rel_diff_max"))
            parts.append(f"{d}: {v['stable_points']} stable period-1 points, max rms difference {diffs}")
    if info.get("result_status") not in (None, "completed"):
        parts.append(f"status {info['result_status']}: {info.get('message', '')}")
    return "; ".join(parts)


def hash_of(payload: dict, sort_keys: bool = False) -> str:
    return sha256_text(json.dumps(payload, sort_keys=sort_keys))


@dataclass(frozen=True)
class Stage:
    """One stage of the study pipeline (see the module docstring)."""

    name: str
    kinds: tuple                                   # study kinds: "single", "cases", "bifurcation", ...
    config_hash: Callable | None                   # (cfg, inputs) -> str; None: rewritten every run
    outputs: Callable                              # cfg -> fnmatch patterns of the files it writes
    run: Callable | None = None                    # (Context) -> Outcome, in this process
    tasks: Callable | None = None                  # (cfg, directory, progress) -> [executors.Task]
    after: tuple = ()                              # runs after these stages (when planned)
    needs: tuple = ()                              # ... and only when these finished ("x:*": all)
    reads: tuple = ((), ())                        # (stage names, file endings) whose digests it hashes
    sections: tuple = ()                           # config sections its hash covers
    enabled: Callable = always                     # cfg -> bool
    group: str = ""                                # its --only choice (default: its name)
    per_case: bool = False                         # also runs inside every case of a multi-case study
    draws: bool = False                            # only draws (left out when figures are not wanted)
    on_task: Callable | None = None                # (Context, task stage or None) after each task
    load: Callable | None = None                   # (directory) -> its stored result, when skipped
    describe: Callable = describe_info             # info -> one line for the CLI
    writes_all: bool = False                       # each run writes every literal output (none optional)

    @property
    def only(self) -> str:
        return self.group or self.name

    def owns(self, stage_name: str) -> bool:
        """A manifest record of this stage (its own name or one of its tasks)."""
        return stage_name == self.name or (self.tasks is not None and stage_name.startswith(self.name + ":"))
