"""YAML files read safely: the one loader of calibration, scene and every other YAML input.

:func:`load_yaml` reads a file with PyYAML's parser (libyaml's when PyYAML is built with it) and
builds the document from its events here, without recursion, under three rules:

- **no aliases** (``*name``): an alias repeats a node, and a chain of them (9 levels of 9) makes
  a document of 9^9 values from a few hundred bytes; an alias is refused where it appears;
- **bounded**: at most :data:`MAX_YAML_BYTES` bytes, :data:`MAX_YAML_NODES` values and
  :data:`MAX_YAML_DEPTH` levels of nesting, checked on the event stream before anything is built
  (a deep nesting would otherwise exhaust the stack); a reader may bound the length of a list at
  a given field too (``list_limits={"acquisition.poses": 10000}``), checked as its items are
  read, so that a list too long is refused at its first item too many, not after the whole file
  has been read;
- **YAML 1.2's core schema**: ``1e-6``, ``1E+300``, ``-2e5`` are floats (YAML 1.1, which PyYAML
  follows, reads a float without a dot as a string); ``.inf`` and ``.nan`` stay floats, for the
  schema's range checks to refuse; booleans are ``true``/``false`` only; an integer is digits
  (``0x``, ``0o`` too), at most 1000 of them; any other plain scalar is a string. A key given
  twice, a second document and tags other than the core ones are refused.

Errors are ``ValueError`` naming the file, the line and what was wrong. This module is at the
base of the package: it imports no other area.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

__all__ = [
    "MAX_YAML_BYTES",
    "MAX_YAML_DEPTH",
    "MAX_YAML_NODES",
    "NotYamlError",
    "load_yaml",
    "parse_yaml",
]

#: The largest YAML file read (a scene of 100 000 listed poses is about 5 MB).
MAX_YAML_BYTES = 16 * 2**20
#: The most values (scalars, lists, mappings) in one document.
MAX_YAML_NODES = 2_000_000
#: The deepest nesting of lists and mappings.
MAX_YAML_DEPTH = 64

_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class NotYamlError(ValueError):
    """The text is not YAML at all (a syntax error, or not UTF-8), as opposed to YAML that is
    refused (an alias, too large, too deep)."""


# YAML 1.2's core schema (10.3): null, booleans, integers, floats; any other plain scalar is a
# string (so are quoted ones).
_NULL = frozenset(("", "~", "null", "Null", "NULL"))
_BOOL = {"true": True, "True": True, "TRUE": True, "false": False, "False": False, "FALSE": False}
_INT = re.compile(r"[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+")
_FLOAT = re.compile(r"[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?")
_SPECIAL = {
    **{f"{s}{w}": v for s, v in (("", math.inf), ("+", math.inf), ("-", -math.inf))
       for w in (".inf", ".Inf", ".INF")},
    **{w: math.nan for w in (".nan", ".NaN", ".NAN")},
}  # fmt: skip
_CORE = "tag:yaml.org,2002:"


def _named(what: str, problem: str) -> str:
    return f"{what}: {problem}" if what else problem


def _where(event: Any) -> str:
    mark = getattr(event, "start_mark", None)
    return f"line {mark.line + 1}" if mark is not None else "somewhere"


def _number(text: str, event: Any) -> int | float:
    if _INT.fullmatch(text):
        if len(text) > 1000:
            raise ValueError(f"{_where(event)}: an integer of {len(text)} digits")
        base = 16 if text.startswith("0x") else 8 if text.startswith("0o") else 10
        return int(text[2:] if base != 10 else text, base)
    if _FLOAT.fullmatch(text):
        return float(text)
    if text in _SPECIAL:
        return _SPECIAL[text]
    raise ValueError(f"{_where(event)}: not a number: {text!r}")


def _scalar(event: Any) -> Any:
    text, tag = event.value, event.tag
    if tag in (None, "!") and event.implicit[0]:  # plain: resolved by the core schema
        if text in _NULL:
            return None
        if text in _BOOL:
            return _BOOL[text]
        try:
            return _number(text, event)
        except ValueError:
            if _INT.fullmatch(text):
                raise
            return text
    if tag in (None, "!", _CORE + "str"):
        return text
    if tag == _CORE + "int" and _INT.fullmatch(text):
        return _number(text, event)
    if tag == _CORE + "float":
        return float(_number(text, event))
    if tag == _CORE + "bool" and text in _BOOL:
        return _BOOL[text]
    if tag == _CORE + "null" and text in _NULL:
        return None
    raise ValueError(f"{_where(event)}: the tag {tag} of {text!r} is not read")


def _field(stack: list[list[Any]]) -> str:
    """The dotted name of the node about to be added to the top of ``stack``
    (``acquisition.poses``, ``textures[2].pose``)."""
    name = ""
    for container, key, _, _ in stack:
        if isinstance(container, list):
            name += f"[{len(container)}]"
        else:
            name += f".{key}" if name else str(key)
    return name


def _build(text: str, list_limits: Mapping[str, int] | None = None) -> Any:
    """The one document of ``text``, built from the parser's events without recursion; a list at
    a field of ``list_limits`` is refused at its first item beyond the limit."""
    # [container, pending key, has a pending key, the most items (a list at a bounded field)]
    stack: list[list[Any]] = []
    documents: list[Any] = []
    nodes = 0
    for event in yaml.parse(text, Loader=_Loader):
        if isinstance(event, yaml.AliasEvent):
            raise ValueError(
                f"{_where(event)}: a YAML alias (*{event.anchor}); aliases are not "
                "read: write the values out"
            )
        if isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
            mapping = isinstance(event, yaml.MappingStartEvent)
            if event.tag not in (None, "!", _CORE + ("map" if mapping else "seq")):
                raise ValueError(f"{_where(event)}: the tag {event.tag} is not read")
            if len(stack) >= MAX_YAML_DEPTH:
                raise ValueError(f"{_where(event)}: nested deeper than {MAX_YAML_DEPTH}")
            limit = None
            if list_limits and not mapping:
                field = _field(stack)
                limit = list_limits.get(field)
                limit = None if limit is None else (field, limit)
            stack.append([{} if mapping else [], None, False, limit])
            nodes += 1
            continue
        if isinstance(event, yaml.ScalarEvent):
            value = _scalar(event)
            nodes += 1
        elif isinstance(event, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
            value = stack.pop()[0]
        else:  # stream and document boundaries
            continue
        if nodes > MAX_YAML_NODES:
            raise ValueError(f"more than {MAX_YAML_NODES} values")
        if not stack:
            documents.append(value)
            if len(documents) > 1:
                raise ValueError(f"{_where(event)}: a second document (one is read)")
            continue
        top = stack[-1]
        if isinstance(top[0], list):
            if top[3] is not None and len(top[0]) >= top[3][1]:
                field, limit = top[3]
                raise ValueError(
                    f"{field}: more than {limit} entries (entry {limit + 1} at {_where(event)}); "
                    f"at most {limit} are read"
                )
            top[0].append(value)
        elif not top[2]:
            if isinstance(value, (list, dict)):
                raise ValueError(f"{_where(event)}: a list or mapping as a key")
            if value in top[0]:
                raise ValueError(f"{_where(event)}: the key {value!r} given twice")
            top[1], top[2] = value, True
        else:
            top[0][top[1]] = value
            top[2] = False
    return documents[0] if documents else None


def parse_yaml(text: str, what: str = "YAML", list_limits: Mapping[str, int] | None = None) -> Any:
    """The document of ``text`` under the rules of the module; ``what`` names it in errors
    (``""``: no name); ``list_limits`` bounds the lists at some fields (dotted names from the top
    of the document, ``acquisition.poses``; ``[i]`` for a list's items).

    Raises
    ------
    ValueError
        Not YAML, an alias, too large, too deep, or a bounded list too long (the message starts
        with ``what``).
    """
    if len(text) > MAX_YAML_BYTES:
        raise ValueError(_named(what, f"larger than {MAX_YAML_BYTES // 2**20} MB"))
    try:
        return _build(text, list_limits)
    except yaml.YAMLError as exc:
        problem = f"not valid YAML: {' '.join(str(exc).split())}"
        raise NotYamlError(_named(what, problem)) from None
    except ValueError as exc:
        raise ValueError(_named(what, str(exc))) from None


def load_yaml(
    path: str | Path, what: str | None = None, list_limits: Mapping[str, int] | None = None
) -> Any:
    """The document of the YAML file ``path`` (see the module); ``what`` names it in errors
    (default: the path; ``""``: no name); ``list_limits`` as in :func:`parse_yaml`.

    Raises
    ------
    FileNotFoundError
        When the file does not exist.
    ValueError
        Not UTF-8, not YAML, an alias, too large, too deep, or a bounded list too long.
    """
    path = Path(path)
    name = str(path) if what is None else what
    size = path.stat().st_size
    if size > MAX_YAML_BYTES:
        raise ValueError(_named(name, f"{size} bytes, larger than {MAX_YAML_BYTES // 2**20} MB"))
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise NotYamlError(
            _named(name, f"not UTF-8 text ({exc.reason} at byte {exc.start})")
        ) from None
    return parse_yaml(text, name, list_limits)
