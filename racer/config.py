"""Loading of the YAML files people edit into validated pydantic models.

Every failure becomes one ConfigError naming the file, the field and what was expected.
"""

from __future__ import annotations

import enum
import os
import re
import reprlib
import types
import typing
from pathlib import Path
from typing import Annotated, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator

from racer.errors import ConfigError

Model = TypeVar("Model", bound=BaseModel)

DATA_DIR = Path(__file__).parent / "data"
# A name in a file (a track's, a gate's, a camera's, a tuning's): safe in a file name, a log
# topic, a frame id and one line of output.
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$"
SafeName = Annotated[str, Field(pattern=NAME_PATTERN)]
MAX_FILE_BYTES = 1 << 20  # ours: racer's largest file is a few kB
MAX_ALIASES = 1000  # ours: PyYAML's own dump of a 100-camera file uses ~100; a bomb needs millions (and errors print a bounded repr)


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


def _refuse_set(loader, node):  # noqa: ANN001, ANN202
    raise yaml.constructor.ConstructorError(None, None, "!!set is not accepted (a set has no order; write a list)", node.start_mark)


_StrictLoader.add_constructor("tag:yaml.org,2002:set", _refuse_set)

_StrictLoader.yaml_implicit_resolvers = {
    k: [(tag, rx) for tag, rx in v if tag not in ("tag:yaml.org,2002:bool", "tag:yaml.org,2002:int", "tag:yaml.org,2002:float")]
    for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_StrictLoader.add_implicit_resolver("tag:yaml.org,2002:bool", re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"), list("tTfF"))
_StrictLoader.add_implicit_resolver("tag:yaml.org,2002:int", re.compile(r"^[-+]?[0-9]+$"), list("-+0123456789"))
_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^(?:[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][-+]?[0-9]+)?|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"),
    list("-+0123456789."),
)
_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9][0-9_]*)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def bounded(default: float, lo: float, hi: float, doc: str):  # noqa: ANN201 - a pydantic FieldInfo
    """A number field with its default, its range [lo, hi] and a description (paper or ours)."""
    return Field(default=default, ge=lo, le=hi, description=doc)


def _takes(annotation: object, kind: type) -> bool:
    """Whether a field's annotation accepts values of `kind` (through unions, lists, tuples,
    Annotated and Literal)."""
    if annotation is kind or (kind is str and annotation is typing.Any):
        return True
    if isinstance(annotation, type) and issubclass(annotation, enum.Enum):  # an enum of texts takes its values' kind
        return any(isinstance(m.value, kind) for m in annotation)
    if typing.get_origin(annotation) is typing.Literal:
        return any(isinstance(a, kind) for a in typing.get_args(annotation))
    return any(_takes(a, kind) for a in typing.get_args(annotation))


def _only_bool(annotation: object) -> bool:
    """bool, or bool | None."""
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    return annotation is bool or (typing.get_origin(annotation) in (typing.Union, types.UnionType) and args == [bool])


def _has(value: object, kind: type) -> bool:
    if isinstance(value, kind):
        return True
    return isinstance(value, (list, tuple)) and any(isinstance(v, kind) for v in value)


class StrictModel(BaseModel):
    """Base of every file model: unknown keys are errors, values are immutable, numbers are
    finite (no NaN or inf) and a boolean is never taken for a number (`yaw_deg: true`)."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=False, allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _types_as_written(cls, value: object, info: ValidationInfo) -> object:
        """No silent conversions of what a person wrote: `true` is not 1, "90" is not 90,
        `no` or 0 is not false."""
        field = cls.model_fields.get(info.field_name) if info.field_name is not None else None
        if field is None:
            return value
        if _only_bool(field.annotation):
            if value is not None and not isinstance(value, bool):
                raise ValueError(f"expected true or false, got {_short(value, 40)}")
            return value
        if _has(value, bool) and not _takes(field.annotation, bool):
            raise ValueError("expected a number or text, got a boolean (true/false)")
        if _has(value, str) and not _takes(field.annotation, str):
            raise ValueError(f"expected a number, got text {_short(value, 40)} (write numbers without quotes)")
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
        if path.is_dir():
            raise ConfigError(str(path), "", "is a folder; expected a YAML file")
        if path.exists() and not path.is_file():
            raise ConfigError(str(path), "", "not a regular file (a pipe or a device would never end)")
        with open(path, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
        if len(raw) > MAX_FILE_BYTES:
            raise ConfigError(str(path), "", f"more than {MAX_FILE_BYTES} bytes; expected a racer file of at most that")
        text = raw.decode("utf-8")
    except FileNotFoundError:
        raise ConfigError(str(path), "", "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(str(path), "", f"cannot read file ({exc.__class__.__name__})") from None
    return parse_yaml(text, str(path))


def parse_yaml(text: str, source: str) -> object:
    """YAML text read as racer reads its files (strictly), errors naming `source`."""
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except ValueError as exc:  # a scalar PyYAML resolved as a number but cannot convert
        raise ConfigError(source, "", f"unreadable YAML: {_short(str(exc))}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError(source, where, f"unreadable YAML: {getattr(exc, 'problem', None) or 'invalid YAML'}") from None


def validate(data: object, model: type[Model], source: str) -> Model:
    """Parsed YAML validated as `model`; raises ConfigError with one line."""
    if not isinstance(data, dict):
        raise ConfigError(source, "", f"expected a mapping of fields at the top, got {type(data).__name__}")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise ConfigError(source, _field_path(tuple(err["loc"])), _expected(err)) from None


def load_model(path: Path, model: type[Model]) -> Model:
    """Reads `path` and validates it as `model`; raises ConfigError with one line."""
    return validate(read_yaml(path), model, str(path))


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
    hint = f"; a file of that name is here: write ./{name_or_path} to use it" if name_or_path and Path(name_or_path).is_file() else ""
    raise ConfigError(_short(name_or_path, 80).strip("'"), "", f"not a shipped {kind.rstrip('s')} (shipped: {names}){hint}; a file path ends in .yaml or holds a /")


def shipped_names(kind: str) -> list[str]:
    return sorted(p.stem for p in (DATA_DIR / kind).glob("*.yaml"))
