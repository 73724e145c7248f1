"""Pages generated when the docs build, so they never go stale.

- ``api/<module>.rst``: one page per public module of every subpackage (found by walking the
  installed package; private modules, ``_name``, are left out), each an ``automodule`` of the
  objects the module defines (re-exported names are documented where they are defined).
- ``studies/<name>.md``: one page per committed study folder ``studies/*/`` with its README and
  its figures (copied next to the page), and ``studies/index.md`` listing them with the main
  figure of each.
- ``study_file``: section links to headings that end in the section name are resolved.

The generated folders are ignored by git (docs/.gitignore).
"""
from __future__ import annotations

import pkgutil
import re
import shutil
from pathlib import Path

# the subpackages of the API reference, in the order of the layers (bottom first)
API_PACKAGES = ("gearhbm.model", "gearhbm.results", "gearhbm.numerics", "gearhbm.design",
                "gearhbm.plotting", "gearhbm.study")
BOTTOM_MODULES = ("gearhbm", "gearhbm.errors", "gearhbm.fourier", "gearhbm.io", "gearhbm.validation",
                  "gearhbm.progress", "gearhbm.caches")
# relative links in a study README to files the site does not carry become inline code
LINK = re.compile(r"(?<!!)\[([^\]]+)\]\((?!https?:|#)([^)]+)\)")


def _modules(package: str) -> list[str]:
    import importlib
    pkg = importlib.import_module(package)
    names = [package]
    for info in pkgutil.walk_packages(pkg.__path__, prefix=package + "."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return names


def _write_if_changed(path: Path, text: str) -> None:
    # an unchanged page keeps its mtime, so incremental builds stay incremental
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


def write_api_pages(docs: Path) -> None:
    out = docs / "api" / "generated"
    if out.exists():
        shutil.rmtree(out)
    import importlib
    groups = [("gearhbm (bottom layer)", [m for m in BOTTOM_MODULES if importlib.util.find_spec(m)])]
    groups += [(p, _modules(p)) for p in API_PACKAGES]
    index = ["Modules", "=======", ""]
    for title, mods in groups:
        index += [title, "-" * len(title), "", ".. toctree::", "   :maxdepth: 1", ""]
        for m in mods:
            index.append(f"   {m}")
            head = f"``{m}``"
            # each object is documented once, where it is defined: a package's re-exports
            # (its __all__) only point there, they are not documented again
            _write_if_changed(out / f"{m}.rst",
                              f"{head}\n{'=' * len(head)}\n\n.. automodule:: {m}\n   :ignore-module-all:\n")
        index.append("")
    _write_if_changed(out / "index.rst", "\n".join(index))


def _study_title(readme: str, name: str) -> str:
    for line in readme.splitlines():
        if line.startswith("# "):
            return line[2:].strip()
    return name


def _main_figure(readme: str, figures: list[Path]) -> str:
    # the first figure the README shows, else the rms figure (Figs. 2, 6-11), else the first
    shown = re.findall(r"\]\(figures/([^)]+)\)", readme)
    if shown:
        return shown[0]
    rms = [f.name for f in figures if "rms" in f.name]
    return rms[0] if rms else figures[0].name


def write_study_pages(docs: Path, root: Path) -> None:
    out = docs / "studies"
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    rows = []
    for folder in sorted(p for p in (root / "studies").iterdir() if (p / "study.toml").is_file()):
        name = folder.name
        readme_file = folder / "README.md"
        readme = readme_file.read_text(encoding="utf-8") if readme_file.is_file() else f"# {name}\n"
        figures = sorted((folder / "figures").glob("*.png")) if (folder / "figures").is_dir() else []
        for fig in figures:
            (out / name / "figures").mkdir(parents=True, exist_ok=True)
            shutil.copy2(fig, out / name / "figures" / fig.name)
        body = LINK.sub(lambda m: f"{m.group(1)} (`{m.group(2)}`)", readme)
        # the README's images point at figures/...: make them relative to this page
        body = body.replace("](figures/", f"]({name}/figures/")
        shown = set(re.findall(r"\]\(" + re.escape(name) + r"/figures/([^)]+)\)", body))
        parts = [body.rstrip(), "", "## Figures", ""]
        for fig in figures:
            if fig.name not in shown:
                parts += [f"![{fig.stem}]({name}/figures/{fig.name})", ""]
        parts += ["## The study file", "", f"`studies/{name}/study.toml`:", "", "```toml",
                  (folder / "study.toml").read_text(encoding="utf-8").rstrip(), "```", ""]
        (out / f"{name}.md").write_text("\n".join(parts), encoding="utf-8")
        title = _study_title(readme, name)
        main = f"{name}/figures/{_main_figure(readme, figures)}" if figures else None
        rows.append((name, title, main))
    idx = ["# Gallery of the committed studies", "",
           "Every folder under `studies/` of the repository, with its README and figures as "
           "committed (this page is generated from the folders when the docs build). "
           "`gearhbm verify studies/NAME --jobs 2` recomputes any of them and compares.", "",
           "```{toctree}", ":hidden:", ""]
    idx += [n for n, _, _ in rows]
    idx += ["```", ""]
    for name, title, main in rows:
        idx += [f"## [{title}]({name}.md)", ""]
        if main:
            idx += [f"```{{image}} {main}", f":alt: {name}", ":width: 480px", f":target: {name}.html", "```", ""]
    (out / "index.md").write_text("\n".join(idx), encoding="utf-8")


def _slug(title: str) -> str:
    # the anchor myst (and GitHub) give a heading: lower case, punctuation dropped, spaces to "-"
    return re.sub(r"\s", "-", re.sub(r"[^\w\s-]", "", title.strip().lower()))


def resolve_section_links(text: str) -> str:
    """Point ``](#name)`` at the one heading whose anchor ends in ``-name`` when no heading is ``#name``.

    docs/study_file.md (generated from the schema) links ``[gears](#gears)`` to the heading
    "3. Dimensional gear data: `[gears]`"; on the site such a link would otherwise fall through to
    the Python objects named ``gears``.
    """
    slugs = {_slug(m.group(1)) for m in re.finditer(r"^#+\s+(.*)$", text, flags=re.M)}

    def fix(m):
        anchor = m.group(1)
        if anchor in slugs:
            return m.group(0)
        ends = [s for s in slugs if s.endswith("-" + anchor)]
        return f"](#{ends[0]})" if len(ends) == 1 else m.group(0)
    return re.sub(r"\]\(#([\w-]+)\)", fix, text)


def _source_read(app, docname, source) -> None:
    if docname == "study_file":
        source[0] = resolve_section_links(source[0])


def _generate(app) -> None:
    docs = Path(app.srcdir)
    write_api_pages(docs)
    write_study_pages(docs, docs.parent)


def setup(app):
    app.connect("builder-inited", _generate)
    app.connect("source-read", _source_read)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
