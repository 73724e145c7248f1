"""Read the package's plain-text docstrings as reStructuredText (before napoleon sees them).

gearhbm's docstrings are written to be read in a terminal: ``name : what it is`` lists whose
long lines continue with a hanging indent, formulas such as ``|x_k - x|`` and ``fn(*args)``,
and indented formulas or TOML after a line ending in ``:``. Read as reStructuredText these
would be definition lists, substitutions, emphasis and block quotes. This hook, run on the raw
docstring outside the numpy sections (``Parameters`` / ``----------`` ... which napoleon parses
itself), joins hanging continuation lines to their line, turns an indented block after a line
ending in ``:`` into a literal block, and escapes ``|``, unpaired ``*`` and a ``_`` that ends a word. Docstrings of properties
and attributes keep their text (napoleon would read their first line as 'type: text').
"""
from __future__ import annotations

import re

SECTION_RULE = re.compile(r"^\s*-{3,}\s*$")
CODE = re.compile(r"(``.+?``|`[^`]+`_?|:[a-z]+:`[^`]+`)")   # inline literals and roles stay as they are


WORD_UNDERSCORE = re.compile(r"(\w)_(?=\s|$|[.,;:)\]*])")


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def _escape_stars(text: str) -> str:
    out, i = [], 0
    while i < len(text):
        c = text[i]
        if c == "*":
            if text.startswith("**", i):               # strong emphasis: keep if it closes
                end = text.find("**", i + 2)
                if end > i + 2 and not text[i + 2].isspace():
                    out.append(text[i:end + 2])
                    i = end + 2
                    continue
                out.append(r"\*\*")
                i += 2
                continue
            prev = text[i - 1] if i else " "
            nxt = text[i + 1] if i + 1 < len(text) else " "
            end = text.find("*", i + 1)
            paired = (prev in " (\"'" and not nxt.isspace() and end > i + 1
                      and not text[end - 1].isspace()
                      and (end + 1 == len(text) or not text[end + 1].isalnum()))
            if paired:
                out.append(text[i:end + 1])
                i = end + 1
                continue
            out.append(r"\*")
            i += 1
            continue
        out.append(c)
        i += 1
    return "".join(out)


def _escape(line: str) -> str:
    parts = CODE.split(line)
    for k in range(0, len(parts), 2):                  # even parts are outside code spans
        text = WORD_UNDERSCORE.sub(r"\1\\_", parts[k].replace("|", r"\|"))   # "sweep_ " is no link
        parts[k] = _escape_stars(text)
    return "".join(parts)


def rst_lines(lines: list[str]) -> list[str]:
    # the numpy sections start at the first "Title" + "-----" pair; napoleon reads those
    cut = next((k - 1 for k in range(1, len(lines)) if SECTION_RULE.match(lines[k]) and lines[k - 1].strip()),
               len(lines))
    head, tail = lines[:cut], lines[cut:]
    out: list[str] = []
    literal_indent = None                              # indent of the line that opened a literal block
    for line in head:
        if literal_indent is not None:
            if not line.strip() or _indent(line) > literal_indent:
                out.append(line)
                continue
            literal_indent = None
        if line.strip() and out and out[-1].strip() and _indent(line) > _indent(out[-1]) \
                and not out[-1].rstrip().endswith("::"):
            out[-1] = out[-1].rstrip() + " " + _escape(line.strip())      # hanging continuation
            continue
        if not line.strip() and out and out[-1].rstrip().endswith(":") and not out[-1].rstrip().endswith("::"):
            out[-1] = out[-1].rstrip() + ":"            # "...:" + indented block: a literal block
            literal_indent = _indent(out[-1])
            out.append(line)
            continue
        out.append(_escape(line) if line.strip() else line)
    # inside the numpy sections only the inline escapes apply
    return out + [_escape(l) if l.strip() and not SECTION_RULE.match(l) else l for l in tail]


# napoleon reads the first line of a property's or attribute's docstring as "type: text"; here
# those docstrings are sentences ("The NI sweeps that ran, {'up': ...}"), so they keep their text
ONE_LINE_KINDS = ("attribute", "data", "property")
_before_napoleon: dict = {}


def _process(app, what, name, obj, options, lines):
    lines[:] = rst_lines(list(lines))
    if what in ONE_LINE_KINDS:
        _before_napoleon[name] = list(lines)


def _restore(app, what, name, obj, options, lines):
    if what in ONE_LINE_KINDS and name in _before_napoleon:
        lines[:] = _before_napoleon.pop(name)


def setup(app):
    app.connect("autodoc-process-docstring", _process, priority=400)   # before napoleon (500)
    app.connect("autodoc-process-docstring", _restore, priority=600)   # after it
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
