"""Loading of the YAML files people edit into validated pydantic models.

Every failure becomes one ConfigError naming the file, the field and what was expected.
"""

from __future__ import annotations

from pathlib import Path
from typing import TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from racer.errors import ConfigError

Model = TypeVar("Model", bound=BaseModel)

DATA_DIR = Path(__file__).parent / "data"


def bounded(default: float, lo: float, hi: float, doc: str):  # noqa: ANN201 - a pydantic FieldInfo
    """A number field with its default, its range [lo, hi] and a description (paper or ours)."""
    return Field(default=default, ge=lo, le=hi, description=doc)


class StrictModel(BaseModel):
    """Base of every file model: unknown keys are errors, values are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=False)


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
    msg = err.get("msg", "invalid value")
    return f"{msg} (got {err.get('input')!r})" if "input" in err and kind != "model_type" else msg


def read_yaml(path: Path) -> object:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(str(path), "", "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(str(path), "", f"cannot read file ({exc.__class__.__name__})") from None
    try:
        return yaml.safe_load(text)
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


def resolve(name_or_path: str, kind: str) -> Path:
    """A shipped name (e.g. 'austin') or a path to a YAML file."""
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or candidate.exists():
        return candidate
    shipped = DATA_DIR / kind / f"{name_or_path}.yaml"
    if shipped.exists():
        return shipped
    names = ", ".join(shipped_names(kind))
    raise ConfigError(name_or_path, "", f"no such file, and not a shipped {kind[:-1]} (shipped: {names})")


def shipped_names(kind: str) -> list[str]:
    return sorted(p.stem for p in (DATA_DIR / kind).glob("*.yaml"))
