"""Loading of the YAML files people edit into validated pydantic models.

Every failure becomes one ConfigError naming the file, the field and what was expected.
"""

from __future__ import annotations

import os
import re
import reprlib
import typing
from pathlib import Path
from typing import TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator

from racer.errors import ConfigError

Model = TypeVar("Model", bound=BaseModel)

DATA_DIR = Path(__file__).parent / "data"
MAX_FILE_BYTES = 1 << 20  # ours: racer's largest file is a few kB
MAX_ALIASES = 64  # ours: racer's files need none; a few are harmless, thousands are a bomb


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader, stricter: a key given twice is an error (PyYAML keeps the last),
    aliases are bounded, and YAML 1.2's floats (1e-3, not only 1.0e-3) are numbers."""

    def __init__(self, stream) -> None:  # noqa: ANN001
        super().__init__(stream)
        self._aliases = 0

    def compose_node(self, parent, index):  # noqa: ANN001, ANN201
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                event = self.peek_event()
                raise yaml.constructor.ConstructorError(None, None, f"more than {MAX_ALIASES} aliases", event.start_mark)
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):  # noqa: ANN001, ANN201, FBT002
        seen: set = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # `<<: *base` then an override of one of base's keys is not a repeat
            key = self.construct_object(key_node, deep=True)
            if isinstance(key, (str, int, float, bool)) and key in seen:
                raise yaml.constructor.ConstructorError(None, None, f"key {str(key)[:40]!r} given twice", key_node.start_mark)
            seen.add(key) if isinstance(key, (str, int, float, bool)) else None
        return super().construct_mapping(node, deep=deep)


_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9][0-9_]*)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def bounded(default: float, lo: float, hi: float, doc: str):  # noqa: ANN201 - a pydantic FieldInfo
    """A number field with its default, its range [lo, hi] and a description (paper or ours)."""
    return Field(default=default, ge=lo, le=hi, description=doc)


def _takes_bool(annotation: object) -> bool:
    if annotation is bool:
        return True
    return any(_takes_bool(a) for a in typing.get_args(annotation))


def _has_bool(value: object) -> bool:
    if isinstance(value, bool):
        return True
    return isinstance(value, (list, tuple)) and any(isinstance(v, bool) for v in value)


class StrictModel(BaseModel):
    """Base of every file model: unknown keys are errors, values are immutable, numbers are
    finite (no NaN or inf) and a boolean is never taken for a number (`yaw_deg: true`)."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=False, allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _no_bool_for_numbers(cls, value: object, info: ValidationInfo) -> object:
        if _has_bool(value) and info.field_name is not None:
            field = cls.model_fields.get(info.field_name)
            if field is not None and not _takes_bool(field.annotation):
                raise ValueError("expected a number or text, got a boolean (true/false)")
        return value


def _field_path(loc: tuple) -> str:
    parts: list[str] = []
    for item in loc:
        if isinstance(item, int):
            parts.append(f"[{item}]")
        else:
            parts.append(("." if parts else "") + str(item))
    return "".join(parts)


def _expected(err: dict) -> str:
    kind = err.get("type", "")
    if kind == "missing":
        return "missing; this field is required"
    if kind == "extra_forbidden":
        return "unknown key"
    msg = err.get("msg", "invalid value").removeprefix("Value error, ")
    if kind == "string_pattern_mismatch":
        msg = "expected letters, digits and _ . - (at most 64, the first a letter or digit), so that it is safe as a file name"
    if not err.get("loc") or kind == "model_type" or "got" in msg:
        return msg  # the whole object, or a message that already says what it got
    return f"{msg} (got {_short(err.get('input'))})" if "input" in err else msg


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict, _REPR.maxstring, _REPR.maxother = 2, 4, 4, 4, 60, 60


def _short(value: object, limit: int = 80) -> str:
    """A value as an error shows it: a bounded repr (an alias-expanded list of 1e8 items is
    never formatted whole), cut to `limit` characters."""
    text = _REPR.repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def read_yaml(path: Path) -> object:
    try:
        if path.stat().st_size > MAX_FILE_BYTES:
            raise ConfigError(str(path), "", f"file of {path.stat().st_size} bytes; expected a racer file of at most {MAX_FILE_BYTES} bytes")
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(str(path), "", "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(str(path), "", f"cannot read file ({exc.__class__.__name__})") from None
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except ValueError as exc:  # a scalar PyYAML resolved as a number but cannot convert
        raise ConfigError(str(path), "", f"unreadable YAML: {_short(str(exc))}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise ConfigError(str(path), where, f"unreadable YAML: {problem}") from None


def load_model(path: Path, model: type[Model]) -> Model:
    """Reads `path` and validates it as `model`; raises ConfigError with one line."""
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError(str(path), "", f"expected a mapping of fields at the top, got {type(data).__name__}")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise ConfigError(str(path), _field_path(tuple(err["loc"])), _expected(err)) from None


def is_path(name_or_path: str) -> bool:
    """The rule: a value ending in .yaml or .yml, or holding a path separator, is a file path;
    any other value is a shipped name. So a file called `demo` in the current folder never
    shadows the shipped track (write ./demo for it)."""
    return name_or_path.endswith((".yaml", ".yml")) or "/" in name_or_path or (os.sep != "/" and os.sep in name_or_path)


def resolve(name_or_path: str, kind: str) -> Path:
    """A shipped name (e.g. 'austin') or a path to a YAML file, by `is_path`'s rule."""
    if is_path(name_or_path):
        return Path(name_or_path)
    shipped = DATA_DIR / kind / f"{name_or_path}.yaml"
    if name_or_path in shipped_names(kind):
        return shipped
    names = ", ".join(shipped_names(kind))
    hint = f"; a file of that name is here: write ./{name_or_path} to use it" if Path(name_or_path).exists() else ""
    raise ConfigError(_short(name_or_path, 80).strip("'"), "", f"not a shipped {kind.rstrip('s')} (shipped: {names}){hint}; a file path ends in .yaml or holds a /")


def shipped_names(kind: str) -> list[str]:
    return sorted(p.stem for p in (DATA_DIR / kind).glob("*.yaml"))
