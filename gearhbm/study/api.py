"""``gearhbm.Study``: a study file as a Python object, run in memory or into a folder.

    study = gearhbm.Study.load("studies/fig02_frequency_response")
    res = study.run(stages=["hbm"])          # nothing written: a temporary folder is used
    res.branch                               # the gearhbm.Branch
    study.hb, study.model, study.continuation_options, ...

``run(out=folder)`` writes that folder (study.toml, results/, figures/, manifest.json) and
resumes what is already there; ``run(out=study.folder)`` runs the study in its own folder.
"""
from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from gearhbm.errors import ConfigError
from gearhbm.io import atomic_write_text
from gearhbm.study.config import STUDY_FILE, build_model
from gearhbm.study.runner import load_config, run_study
from gearhbm.study.stages.hbm import continuation_kwargs, harmonic_balance


@dataclass
class StudyResults:
    """What a run computed, in memory, by stage name; and its manifest."""

    values: dict = field(default_factory=dict)
    manifest: dict = field(default_factory=dict)
    folder: Path | None = None            # where the files are (None: nothing was kept)

    def __getitem__(self, stage: str):
        return self.values[stage]

    @property
    def branch(self):
        """The HBM branch (a gearhbm.Branch), if the hbm stage ran."""
        return self.values.get("hbm")

    @property
    def sweeps(self) -> dict:
        """The NI sweeps that ran, {"up": SweepResult, "down": SweepResult}."""
        return {k[3:]: v for k, v in self.values.items() if k in ("ni_up", "ni_down")}

    @property
    def status(self) -> str:
        return self.manifest.get("status", "")


class Study:
    """A validated study: its config, model, solver and options; ``run`` computes it."""

    def __init__(self, text: str, folder: Path | None = None):
        self.text = text
        self.folder = folder               # the study's own folder (None for a TOML string)
        with tempfile.TemporaryDirectory(prefix="gearhbm-study-") as tmp:
            path = Path(tmp) / STUDY_FILE
            path.write_text(text, encoding="utf-8")
            self.config = load_config(path)

    @classmethod
    def load(cls, path=None, *, text: str | None = None) -> "Study":
        """From a study folder, a study.toml, or (``text=``) the TOML text itself."""
        if (path is None) == (text is None):
            raise ConfigError("Study.load", path, "a study folder or file, or text=TOML (one of them)")
        if text is not None:
            return cls.loads(text)
        p = Path(path)
        file = p / STUDY_FILE if p.is_dir() else p
        if not file.is_file():
            raise ConfigError("study.toml", str(file), "an existing study file or folder")
        try:
            text = file.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as err:
            raise ConfigError("study.toml", str(file), f"a readable UTF-8 file ({type(err).__name__})") from None
        return cls(text, folder=file.parent)

    @classmethod
    def loads(cls, text: str) -> "Study":
        """From the TOML text of a study file."""
        return cls(text)

    # --- what the study configures ------------------------------------------------------------------
    @property
    def kind(self) -> str:
        return self.config.kind

    @property
    def params(self):
        return self.config.params()

    @property
    def model(self):
        """The GearTrainModel of the study's [model] (smoothing from [hbm])."""
        return build_model(self.config)

    @property
    def hb(self):
        """The HarmonicBalance configured by [hbm]."""
        return harmonic_balance(self.config)

    @property
    def continuation_options(self):
        return self.config.continuation.make_options()

    @property
    def continuation_kwargs(self) -> dict:
        """Keyword arguments for gearhbm.continuation(study.hb, **kwargs)."""
        return continuation_kwargs(self.config)

    @property
    def floquet_options(self):
        return self.config.stability.make_options()

    @property
    def ni_options(self):
        return self.config.ni.make_options() if self.config.ni is not None else None

    # --- running ---------------------------------------------------------------------------------------
    def run(self, stages=None, out=None, force: bool = False, progress: bool = False, jobs: int = 1,
            on_failure: str = "raise") -> StudyResults:
        """Run the study (or the stage groups `stages`, e.g. ["hbm"]); results in memory.

        With `out` the files are written to that folder (which then also holds the study file);
        without, a temporary folder is used and removed afterwards.
        """
        groups = [stages] if isinstance(stages, str) else list(stages or [None])
        if out is None:
            with tempfile.TemporaryDirectory(prefix="gearhbm-run-") as tmp:
                return self._run_in(Path(tmp), groups, force, progress, jobs, on_failure, keep=False)
        return self._run_in(Path(out), groups, force, progress, jobs, on_failure, keep=True)

    def _run_in(self, folder: Path, groups, force, progress, jobs, on_failure, keep: bool) -> StudyResults:
        folder.mkdir(parents=True, exist_ok=True)
        file = folder / STUDY_FILE
        if self.folder is None or file.resolve() != (self.folder / STUDY_FILE).resolve():
            if self.folder is not None:
                shutil.copy2(self.folder / STUDY_FILE, file)
            else:
                atomic_write_text(file, self.text)
        values: dict = {}
        manifest = {}
        for only in groups:
            # Figures are drawn only where they are kept (or when they are what was asked for).
            manifest = run_study(folder, only=only, force=force, progress=progress, jobs=jobs,
                                 on_failure=on_failure, figures=keep or only == "figures", values=values)
        return StudyResults(values, manifest, folder if keep else None)

    def __repr__(self) -> str:
        where = self.folder if self.folder is not None else "<text>"
        return f"Study({where}, kind={self.kind!r})"
