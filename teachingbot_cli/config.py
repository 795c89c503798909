"""Reading validated TOML files (protocols, participants, populations).

Every number the study depends on lives in a file a researcher can read and cite; this module
turns such a file into a pydantic model, or into one line that names the file, the key, the
value and what is allowed. A file may ``extends = "other.toml"`` (path relative to itself): the
other file is read first and this one's tables are merged over it, key by key, so a dry-run
protocol states only what differs from the paper's.
"""

from __future__ import annotations

import json
import os
import tempfile
import tomllib
from collections.abc import Mapping
from pathlib import Path
from types import UnionType
from typing import Annotated, Any, Literal, TypeVar, Union, get_args, get_origin

from pydantic import BaseModel, ConfigDict, ValidationError

from teachingbot_cli.errors import ConfigError

M = TypeVar("M", bound=BaseModel)


class Section(BaseModel):
    """Base of every file section: unknown keys are errors (a typo must not pass silently).
    Files are validated strictly (:func:`validate`): ``true`` is never taken for a number."""

    model_config = ConfigDict(extra="forbid", frozen=True)


BOOLEAN_FOR_NUMBER = "true/false where a number (or text) is expected"


def _takes_bool(annotation: Any) -> bool:
    """Whether a field of this type may hold ``true``/``false``."""
    if annotation is bool or annotation is Any:
        return True
    origin = get_origin(annotation)
    args = get_args(annotation)
    if origin is Literal:
        return any(isinstance(a, bool) for a in args)
    if origin is Annotated:
        return _takes_bool(args[0])
    if origin in (Union, UnionType):
        return any(_takes_bool(a) for a in args)
    return False


def _section_of(annotation: Any) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    if get_origin(annotation) is Annotated:
        return _section_of(get_args(annotation)[0])
    return None


def _boolean_for_number(model: type[BaseModel], data: Any, loc: tuple = ()) -> tuple | None:
    """Where ``data`` gives true/false to a field that takes none, if anywhere. Strict
    validation refuses a boolean for a number itself; this finds what it lets through: a
    boolean for a field of integer choices (``level = true`` is ``level = 1`` to pydantic)."""
    if not isinstance(data, Mapping):
        return None
    for name, value in data.items():
        field = model.model_fields.get(name)
        if field is None:
            continue
        sub = _section_of(field.annotation)
        if sub is not None:
            found = _boolean_for_number(sub, value, (*loc, name))
        elif get_origin(field.annotation) is list and get_args(field.annotation) \
                and _section_of(get_args(field.annotation)[0]) is not None \
                and isinstance(value, list):
            item = _section_of(get_args(field.annotation)[0])
            found = next((f for i, v in enumerate(value)
                          if (f := _boolean_for_number(item, v, (*loc, name, i)))), None)
        else:
            found = (*loc, name) if isinstance(value, bool) and \
                not _takes_bool(field.annotation) else None
        if found:
            return found
    return None


def read_toml(path: str | os.PathLike[str], _seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """Read a TOML file, resolving ``extends`` chains; errors are one-line ConfigErrors."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")  # a UTF-8 BOM (some editors write one) is fine
    except FileNotFoundError:
        raise ConfigError(f"{p}: file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: is a directory, expected a TOML file") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not a UTF-8 text file") from None
    except OSError as e:
        raise ConfigError(f"{p}: cannot be read ({e.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: not valid TOML ({e})") from None
    parent = data.pop("extends", None)
    if parent is None:
        return data
    if not isinstance(parent, str):
        raise ConfigError(f"{p}: extends = {parent!r}: must be a file name")
    base_path = (p.parent / parent).resolve()
    if base_path in _seen or base_path == p.resolve():
        raise ConfigError(f"{p}: extends = {parent!r}: circular extends")
    base = read_toml(base_path, (*_seen, p.resolve()))
    return merge(base, data)


def merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """Tables merge recursively; any other value in ``over`` replaces the base's."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def validate(model: type[M], data: Mapping[str, Any], source: str | os.PathLike[str]) -> M:
    """Validate ``data`` (as read from a file) against ``model``, strictly: a value must already
    have its field's type — ``true`` is no number, ``"3"`` no integer, ``2.0`` no count — where
    a lax reading would quietly convert it. Arrays fill tuples (a file has no tuples). The first
    problem becomes a one-line ConfigError."""
    try:
        blob = json.dumps(data, ensure_ascii=False, allow_nan=True)
    except (TypeError, ValueError) as e:  # e.g. a TOML date where none belongs
        raise ConfigError(f"{source}: holds a value that is not a number, text, true/false, "
                          f"array or table ({e})") from None
    where = _boolean_for_number(model, data)
    if where:
        raise ConfigError(f"{source}: {'.'.join(map(str, where))} = "
                          f"{_short(_lookup(data, where))}: {BOOLEAN_FOR_NUMBER}")
    try:
        return model.model_validate_json(blob, strict=True)
    except ValidationError as e:
        raise ConfigError(f"{source}: {describe_validation_error(e, data)}") from None


def load(model: type[M], path: str | os.PathLike[str]) -> M:
    """Read and validate one file."""
    return validate(model, read_toml(path), path)


def describe_validation_error(err: ValidationError, data: Mapping[str, Any]) -> str:
    """``key.sub = value: what is allowed`` for the first error (and how many more)."""
    errors = err.errors(include_url=False)
    first = errors[0]
    loc = ".".join(str(x) for x in first["loc"]) or "(file)"
    msg = first["msg"]
    if first["type"] == "missing":
        text = f"{loc}: missing (required)"
    elif first["type"] == "extra_forbidden":
        text = f"{loc}: unknown key (check the spelling)"
    else:
        value = first.get("input", _lookup(data, first["loc"]))
        if isinstance(value, bool) and first["type"] in _NUMBER_ERRORS:
            msg = BOOLEAN_FOR_NUMBER
        elif msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        text = f"{loc} = {_short(value)}: {msg[0].lower() + msg[1:] if msg else 'invalid'}"
    if len(errors) > 1:
        text += f" (and {len(errors) - 1} more problem{'s' if len(errors) > 2 else ''})"
    return text


def _lookup(data: Any, loc: tuple[Any, ...]) -> Any:
    for key in loc:
        try:
            data = data[key]
        except (KeyError, IndexError, TypeError):
            return None
    return data


_NUMBER_ERRORS = ("int_type", "float_type", "int_from_float", "literal_error", "string_type")


def _short(value: Any, limit: int = 60) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"  # as the file spells it
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def new_file_mode() -> int:
    """The mode a file created now gets (0o666 less the umask), as ``open`` would give it."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:  # Linux: read, not changed
            for line in f:
                if line.startswith("Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write a file so that readers see either the old or the new content, never half. The
    file keeps its mode, or a new one gets the mode any new file gets (not the owner-only
    mode of the temporary file it is written as)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """:func:`atomic_write_text` of bytes (UTF-8 text made as bytes is not decoded and encoded
    again)."""
    from teachingbot_cli.errors import naming_path

    p = Path(path)
    with naming_path(p):
        p.parent.mkdir(parents=True, exist_ok=True)
        try:
            mode = p.stat().st_mode & 0o7777
        except FileNotFoundError:
            mode = new_file_mode()
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
        try:
            os.fchmod(fd, mode)
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, p)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
