"""Validated records (pydantic models) whose errors name the field and what was wrong.

pydantic checks the types, the ranges, the missing and the unknown fields of a mapping read from
a YAML or JSON file; :func:`validate` turns its report into one ``ValueError`` in the project's
words, naming the field by its path (``textures[0].center``) and the value given::

    camera.width: expected a positive integer (pixels), got 0
    textures[0]: unknown field(s) 'yaw'; allowed: center, image, width, yaw_deg
    demo: missing required field 'goal'

The field types below carry their own messages (the checks are written here, pydantic applies
them). This module is at the base of the package, beside ``_core``: it imports no other area.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Annotated, Any, ClassVar, Self, TypeVar

from pydantic import BaseModel, BeforeValidator, ConfigDict, ValidationError

__all__ = [
    "FiniteFloat",
    "Flag",
    "GreyLevel",
    "Model",
    "PositiveFloat",
    "PositiveInt",
    "Settings",
    "check_choice",
    "check_int",
    "check_registration",
    "check_number",
    "float_list",
    "integer_in",
    "nested_error",
    "number_in",
    "one_of",
    "validate",
]


class Model(BaseModel):
    """A record with no unknown fields, immutable once validated."""

    model_config = ConfigDict(extra="forbid", frozen=True)


def _number(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"expected a number, got {value!r}")
    if not math.isfinite(float(value)):
        raise ValueError(f"expected a finite number, got {value!r}")
    return float(value)


def _positive(value: Any) -> float:
    v = _number(value)
    if v <= 0.0:
        raise ValueError(f"expected a positive number, got {value!r}")
    return v


def _positive_int(value: Any) -> int:
    integral = isinstance(value, int) or (isinstance(value, float) and value.is_integer())
    if isinstance(value, bool) or not integral or value <= 0:
        raise ValueError(f"expected a positive integer (pixels), got {value!r}")
    return int(value)


def _grey_level(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 255:
        raise ValueError(f"expected an integer grey level in [0, 255], got {value!r}")
    return value


def float_list(n: int, bound: float | None = None) -> Any:
    """The type of a list of ``n`` finite numbers (read as a tuple of floats), each within
    ``[-bound, bound]`` when ``bound`` is given."""

    def check(value: Any) -> tuple[float, ...]:
        if not isinstance(value, (list, tuple)) or len(value) != n:
            raise ValueError(f"expected a list of {n} numbers, got {value!r:.200}")
        out = []
        for i, v in enumerate(value):
            try:
                out.append(_number(v))
            except ValueError as exc:
                raise ValueError(f"[{i}]: {exc}") from None
            if bound is not None and abs(out[-1]) > bound:
                raise ValueError(f"[{i}]: expected a number within +-{bound:g}, got {v!r}")
        return tuple(out)

    return Annotated[tuple[float, ...], BeforeValidator(check)]


def _named(name: str, problem: str) -> str:
    return f"{name}: {problem}" if name else problem


def _bounds(minimum: float | None, maximum: float | None, above: bool) -> str:
    low = "" if minimum is None else (f"> {minimum}" if above else f">= {minimum}")
    high = "" if maximum is None else f"<= {maximum}"
    return " and ".join(b for b in (low, high) if b)


def check_int(
    value: Any, name: str = "", minimum: int | None = None, maximum: int | None = None
) -> int:
    """``value`` as an int in ``[minimum, maximum]``; ``ValueError`` naming ``name`` otherwise.

    The one range check of integer parameters: library functions call it with the parameter's
    name, the command line (``vmserv.cli.arguments``) with the option's.
    """
    integral = isinstance(value, int) or (isinstance(value, float) and value.is_integer())
    in_range = integral and not (
        (minimum is not None and value < minimum) or (maximum is not None and value > maximum)
    )
    if isinstance(value, bool) or not in_range:
        bounds = _bounds(minimum, maximum, above=False)
        problem = f"expected an integer{' ' + bounds if bounds else ''}, got {value!r}"
        raise ValueError(_named(name, problem))
    return int(value)


def check_number(
    value: Any,
    name: str = "",
    minimum: float | None = None,
    maximum: float | None = None,
    *,
    above: bool = False,
) -> float:
    """``value`` as a finite float in range (``> minimum`` when ``above``); ``ValueError``
    naming ``name`` otherwise (the float counterpart of :func:`check_int`)."""
    ok = not isinstance(value, bool) and isinstance(value, (int, float))
    ok = ok and math.isfinite(float(value))
    if ok and minimum is not None:
        ok = value > minimum if above else value >= minimum
    if ok and maximum is not None:
        ok = value <= maximum
    if not ok:
        bounds = _bounds(minimum, maximum, above)
        problem = f"expected a finite number{' ' + bounds if bounds else ''}, got {value!r}"
        raise ValueError(_named(name, problem))
    return float(value)


def check_choice(value: Any, choices: tuple, name: str = "") -> Any:
    """``value`` when it is one of ``choices``; ``ValueError`` naming ``name`` otherwise."""
    if isinstance(value, bool) or value not in choices:
        raise ValueError(_named(name, f"expected one of {choices}, got {value!r}"))
    return value


def check_registration(kind: Any, what: str, function: Any, role: str) -> str:
    """The one check of a registry's new entry (the robot, descriptor and detector kinds):
    ``kind`` a non-empty name without whitespace (a command-line choice), ``function`` callable;
    ``ValueError`` naming ``what`` (``"robot kind"``) and the ``role`` of the function otherwise."""
    if not isinstance(kind, str) or not kind or any(c.isspace() for c in kind):
        raise ValueError(f"{what}: expected a non-empty name without spaces, got {kind!r}")
    if not callable(function):
        raise ValueError(f"{what} {kind!r}: the {role} must be callable, got {function!r}")
    return kind


def _flag(value: Any) -> bool:
    if not isinstance(value, bool):
        raise ValueError(f"expected true or false, got {value!r}")
    return value


def number_in(minimum: float | None = None, maximum: float | None = None, *, above: bool = False):
    """The type of a finite number in range (``> minimum`` when ``above``), checked by
    :func:`check_number`."""
    return Annotated[
        float, BeforeValidator(lambda v: check_number(v, "", minimum, maximum, above=above))
    ]


def integer_in(minimum: int | None = None, maximum: int | None = None):
    """The type of an integer in ``[minimum, maximum]``, checked by :func:`check_int`."""
    return Annotated[int, BeforeValidator(lambda v: check_int(v, "", minimum, maximum))]


def one_of(*choices: Any):
    """The type of one of ``choices``, checked by :func:`check_choice`."""
    return Annotated[Any, BeforeValidator(lambda v: check_choice(v, choices))]


FiniteFloat = Annotated[float, BeforeValidator(_number)]
Flag = Annotated[bool, BeforeValidator(_flag)]
PositiveFloat = Annotated[float, BeforeValidator(_positive)]
PositiveInt = Annotated[int, BeforeValidator(_positive_int)]
GreyLevel = Annotated[int, BeforeValidator(_grey_level)]

M = TypeVar("M", bound=BaseModel)


def _where(prefix: str, loc: tuple) -> str:
    out = prefix
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out = f"{out}.{part}" if out else str(part)
    return out


def _message(model: type[BaseModel], errors: list[dict], prefix: str, root: str) -> str:
    """The first error in the order a reader fixes them: unknown fields, missing ones, values."""
    extra = [e for e in errors if e["type"] == "extra_forbidden"]
    if extra:
        parent = extra[0]["loc"][:-1]
        names = [e["loc"][-1] for e in extra if e["loc"][:-1] == parent]
        allowed = _fields_at(model, parent)
        return (
            f"{_where(prefix, parent) or root}: unknown field(s) "
            f"{', '.join(map(repr, names))}; allowed: {', '.join(sorted(allowed))}"
        )
    for e in errors:
        loc = e["loc"]
        if e["type"] == "missing":
            return f"{_where(prefix, loc[:-1]) or root}: missing required field '{loc[-1]}'"
    e = errors[0]
    where = _where(prefix, e["loc"]) or root
    if e["type"] == "value_error":
        text = str(e["ctx"]["error"])
        return f"{where}{text}" if text.startswith(("[", ".")) else f"{where}: {text}"
    if e["type"] in ("model_type", "dict_type", "model_attributes_type"):
        return f"{where}: expected a mapping, got {e['input']!r}"
    return f"{where}: {e['msg'].lower()}, got {e['input']!r}"


def _fields_at(model: type[BaseModel], loc: tuple) -> list[str]:
    """Field names of the model found at ``loc`` (list indices skipped)."""
    current: Any = model
    for part in loc:
        if isinstance(part, int):
            continue
        info = current.model_fields[part]
        current = _model_in(info.annotation)
    return list(current.model_fields)


def _model_in(annotation: Any) -> Any:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()):
        found = _model_in(arg)
        if found is not None:
            return found
    return None


def validate(
    model: type[M],
    data: Any,
    where: str,
    *,
    prefixed: bool = True,
    mapping_hint: str | Callable[[], str] = "",
) -> M:
    """``model`` validated from ``data``; ``ValueError`` naming the field (prefixed ``where``).

    Parameters
    ----------
    model : a :class:`pydantic.BaseModel` subclass
    data : the mapping read from a file
    where : the name of the record in messages (``"camera"``, ``"scene"``)
    prefixed : name a field ``where.field`` (true) or ``field`` alone, ``where`` naming only the
        record itself (false: for a file whose top-level fields are names of their own)
    mapping_hint : what the message says is expected when ``data`` is not a mapping
    """
    if not isinstance(data, Mapping):
        hint = mapping_hint() if callable(mapping_hint) else mapping_hint
        raise ValueError(f"{where}: expected a mapping{' ' + hint if hint else ''}")
    try:
        return model.model_validate(dict(data))
    except ValidationError as exc:
        errors = exc.errors(include_url=False)
        raise ValueError(_message(model, errors, where if prefixed else "", where)) from None


def nested_error(model: type[BaseModel], exc: ValidationError) -> str:
    """The message of a sub-record's ``ValidationError`` for a validator of the record that holds
    it to raise: ``.field: problem`` (or ``[i]...``), which the holder's field path prefixes."""
    text = _message(model, exc.errors(include_url=False), "", "")
    if text.startswith(": "):
        return text[2:]
    return text if text.startswith("[") else f".{text}"


class Settings(Model):
    """The settings of a stage (features, matching, acquisition, a build): built by keyword or
    read from a mapping, every value checked by pydantic; a wrong one raises one ``ValueError``
    naming the field by its path, prefixed by the settings' name (:attr:`where`)::

        match settings.ratio: expected a finite number > 0.0 and <= 1.0, got 0
        feature settings.detector.quality: expected a finite number > 0.0 and <= 1.0, got 2
    """

    #: The name of the settings in messages.
    where: ClassVar[str] = "settings"

    def __init__(self, /, **values: Any) -> None:
        try:
            super().__init__(**values)
        except ValidationError as exc:
            errors = exc.errors(include_url=False)
            raise ValueError(_message(type(self), errors, self.where, self.where)) from None

    # Marked as pydantic's own constructor, so that validation (``model_validate``, a nested
    # record) does not call it: its errors are reported once, by the outermost record.
    __init__.__pydantic_base_init__ = True  # type: ignore[attr-defined]

    @classmethod
    def from_dict(cls, values: Any) -> Self:
        """Settings from a mapping; ``ValueError`` naming the field."""
        return validate(cls, values, cls.where)

    def replace(self, **changes: Any) -> Self:
        """A copy with some settings changed (checked as at construction)."""
        return type(self)(**{**dict(self), **changes})
