"""The field-declaration engine of the study-file schema.

A section declares its keys once, as a tuple of :class:`Key` (type, default, range, doc).
From that one declaration come the parsing (:func:`parse_keys`, with one-line errors that name the field and its range),
the normalized dict (:func:`keys_to_dict`), the section's frozen dataclass (:func:`section`),
the key tables of ``docs/study_file.md`` and the JSON Schema (``gearhbm.study.reference``).

Bounds may be numbers or functions of the values parsed so far (``time_points >= 2 harmonics
+ 1``), so the order of the keys is the order of the checks.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from gearhbm import validation as v
from gearhbm.errors import ArgumentError, ConfigError

PY_TYPES = {"integer": int, "number": float, "string": str, "boolean": bool, "list": list,
            "table": dict, "any": object}


@dataclass(frozen=True)
class Key:
    """One key of a section.

    ``required`` is the error text when the key is missing (None: optional, ``default`` is
    used). ``parse(name, value, values)`` replaces the type check for composite values.
    ``limit(name, value, values)`` runs after the checks: the resource limit of a size-like key
    (``gearhbm.study.resources``), whose message carries the memory or work estimate.
    ``omit_default``: ``to_dict`` leaves the key out at its default (so adding a key keeps the
    hashes of older studies). The ``*_doc`` texts override what the docs table derives.
    """

    name: str
    type: str
    default: object = None
    doc: str = ""
    required: str | None = None
    gt: object = None
    ge: object = None
    lt: object = None
    le: object = None
    choices: tuple | None = None
    parse: object = None
    omit_default: bool = False
    type_doc: str | None = None
    default_doc: str | None = None
    valid_doc: str | None = None
    json: dict | None = None
    limit: object = None


def _bound(b, values):
    return b(values) if callable(b) else b


def check_value(section: str, key: Key, value, values: dict):
    """One value checked against its declaration (`values`: the keys parsed before it)."""
    out = _checked(section, key, value, values)
    if key.limit is not None:
        key.limit(f"{section}.{key.name}", out, values)
    return out


def _checked(section: str, key: Key, value, values: dict):
    name = f"{section}.{key.name}"
    if key.parse is not None:
        return key.parse(name, value, values)
    if key.type == "integer":
        return v.integer(name, value, ge=_bound(key.ge, values), le=_bound(key.le, values))
    if key.type == "number":
        return v.number(name, value, gt=_bound(key.gt, values), ge=_bound(key.ge, values),
                        lt=_bound(key.lt, values), le=_bound(key.le, values))
    if key.type == "string":
        return v.string(name, value, key.choices)
    if key.type == "boolean":
        return v.boolean(name, value)
    if key.type == "table":
        return dict(v.table(name, value))
    return value


def parse_keys(section: str, keys, d: dict, defaults: dict | None = None, *, check=True) -> dict:
    """{name: value} of every key: checked, defaults (or `defaults` overrides) filled in."""
    if check:
        v.check_keys(section, d, [k.name for k in keys])
    defaults = defaults or {}
    values: dict = {}
    for key in keys:
        if key.name in d:
            values[key.name] = check_value(section, key, d[key.name], values)
        elif key.name in defaults:
            values[key.name] = check_value(section, key, defaults[key.name], values)
        elif key.required is not None:
            raise ConfigError(f"{section}.{key.name}", None, key.required)
        else:
            values[key.name] = key.default
    return values


def keys_to_dict(keys, obj) -> dict:
    """The normalized table of a section: every key with its value (None left out: no TOML null)."""
    out = {}
    for key in keys:
        value = getattr(obj, key.name)
        if value is None or (key.omit_default and value == key.default):
            continue
        out[key.name] = plain(value)
    return out


def plain(value):
    """Tuples as lists and tables copied (the normalized dict is plain TOML/JSON data)."""
    if isinstance(value, (tuple, list)):
        return [plain(x) for x in value]
    if isinstance(value, dict):
        return {k: plain(x) for k, x in value.items()}
    return value


def section(name: str, keys, extra=(), accepted=None):
    """Class decorator: a frozen dataclass with one field per key (plus the class's own fields).

    Keys come first, in declaration order, with their defaults (None for a required key: the
    parser guarantees it is set). Sets ``cls.SECTION``, ``cls.FIELDS`` (the Key tuple),
    ``cls.KEYS`` (their names) and ``cls.ALL_KEYS`` (plus ``extra``: keys a section parses
    itself, its library options). ``accepted`` reorders ALL_KEYS, the list an unknown-key
    error prints, where it differs from the order of the normalized table.
    """
    def wrap(cls):
        own = dict(cls.__dict__.get("__annotations__", {}))
        ann = {k.name: PY_TYPES[k.type] for k in keys}
        for k in keys:
            if isinstance(k.default, (dict, list)):
                setattr(cls, k.name, dataclasses.field(default_factory=lambda d=k.default: type(d)(d)))
            else:
                setattr(cls, k.name, k.default)
        ann.update((k, t) for k, t in own.items() if k not in ann)
        cls.__annotations__ = ann
        cls.SECTION, cls.FIELDS = name, tuple(keys)
        cls.KEYS = tuple(k.name for k in keys)
        cls.ALL_KEYS = tuple(accepted or cls.KEYS) + tuple(extra)
        assert set(cls.ALL_KEYS) == set(cls.KEYS) | set(extra), name
        return dataclass(frozen=True)(cls)
    return wrap


# --- errors of lower layers, re-issued under the study-file name ----------------------------------
def in_section(err: ArgumentError, section: str, keys=()) -> ConfigError:
    """An ArgumentError of a library call as the ConfigError of study-file section `section`.

    Works with bare argument names (``ds``) and with names already prefixed
    (``continuation.ds``): the study-file message is the same either way.
    """
    if err.field == section or err.field.startswith(section + "."):
        return ConfigError(err.field, err.value, err.valid)
    key = err.field.split(".")[-1]
    if key in keys:
        return ConfigError(f"{section}.{key}", err.value, err.valid)
    return err.prefixed(section)


def renamed(err: ArgumentError, mapping: dict, prefix: str | None = None) -> ConfigError:
    """An error of a lower layer under the study-file field the user wrote.

    `mapping` takes a name (dotted or bare) to the study-file field; an unmapped bare name gets
    `prefix` (so library errors naming ``backlash`` or ``model.backlash`` read the same).
    """
    key = err.field.split(".")[-1]
    new = mapping.get(err.field) or mapping.get(key)
    if new is None:
        new = f"{prefix}.{err.field}" if prefix and "." not in err.field else err.field
    return ConfigError(new, err.value, err.valid)


# --- sections whose keys are the fields of a library options class ---------------------------------
def option_keys(cls, docs: dict, limits: dict | None = None, omit_default: tuple = ()) -> tuple:
    """Keys of the TOML-representable fields of a dataclass of options, with declared docs.

    `docs` maps a field to its doc text, or to ``(doc, valid_doc)`` or ``(doc, valid_doc,
    default_doc)``. The library class keeps its defaults and checks its ranges; `limits` maps
    a field to its resource limit (``Key.limit``); the fields in `omit_default` (options older
    study files do not have) get ``Key.omit_default``, see :func:`options_to_dict`.
    """
    limits = limits or {}
    out = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            continue
        if not (isinstance(default, (bool, int, float, str)) or default is None):
            continue
        doc = docs.get(f.name, "")
        doc, valid, default_doc = (doc, None, None) if isinstance(doc, str) else (tuple(doc) + (None,))[:3]
        typ = ("boolean" if isinstance(default, bool) else "integer" if isinstance(default, int) else
               "number" if isinstance(default, float) else "string" if isinstance(default, str) else "any")
        out.append(Key(f.name, typ, default, doc, parse=_typed(typ), valid_doc=valid, default_doc=default_doc,
                       limit=limits.get(f.name), omit_default=f.name in omit_default))
    return tuple(out)


def options_to_dict(keys, options: dict) -> dict:
    """The normalized options of a section: each ``omit_default`` key left out at its default,
    so adding an option keeps the config hashes of older studies."""
    omit = {k.name: k.default for k in keys if k.omit_default}
    return {k: x for k, x in options.items() if not (k in omit and x == omit[k])}


def _typed(typ: str):
    """Type check of an option value (the library class checks the range)."""
    def check(name, value, values):
        if typ == "boolean":
            return v.boolean(name, value)
        if typ == "integer":
            return v.integer(name, value)
        if typ == "number":
            return v.number(name, value)
        if typ == "string":
            return v.string(name, value)
        if not (isinstance(value, (str, bool)) or v.is_number(value)):
            raise ConfigError(name, value, "a number, a string or true/false")
        return float(value) if v.is_number(value) and not isinstance(value, int) else value
    return check


def build_options(section: str, cls, keys, d: dict, overrides: dict | None = None) -> dict:
    """Validated, complete option values (library defaults filled in) of a library class."""
    values = {k.name: k.default for k in keys}
    values.update(overrides or {})
    for key in keys:
        if key.name in d:
            values[key.name] = check_value(section, key, d[key.name], values)
    try:
        obj = cls(**values)
    except ArgumentError as err:
        raise in_section(err, section, values) from None
    except (TypeError, ValueError) as err:
        raise ConfigError(section, d, f"valid options ({err})") from None
    return {k.name: getattr(obj, k.name) for k in keys}
