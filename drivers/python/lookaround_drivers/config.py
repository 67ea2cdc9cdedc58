"""The drivers' TOML files: each section a dataclass whose defaults are the documented values; every key
optional; an unknown section or key, or a value of the wrong type, is an error naming it."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path


class ConfigError(ValueError):
    pass


def load_sections(path: Path | None, sections: dict[str, type]) -> dict:
    """The file's sections as dataclasses (the defaults for a section or key it leaves out)."""
    raw = tomllib.loads(path.read_text()) if path else {}
    unknown = set(raw) - set(sections)
    if unknown:
        raise ConfigError(f"unknown section [{sorted(unknown)[0]}] (known: {', '.join(sections)})")
    return {name: section(name, cls, raw.get(name, {})) for name, cls in sections.items()}


def section(name: str, cls, table: dict):
    """One section's dataclass from its table; every value of its default's type (an int where a float is
    expected is taken)."""
    defaults = cls()
    fields = [f.name for f in dataclasses.fields(cls)]
    values = {}
    for key, value in table.items():
        if key not in fields:
            raise ConfigError(f"[{name}]: unknown key {key!r} (known: {', '.join(fields)})")
        want = type(getattr(defaults, key))
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, want) or (want is int and isinstance(value, bool)):
            raise ConfigError(f"[{name}] {key} = {value!r}: expected a {want.__name__}")
        values[key] = value
    return cls(**values)


def check_channel(name: str) -> None:
    if not 0 < len(name.encode()) <= 63:
        raise ConfigError(f"channel {name!r}: an LCM channel name is 1 to 63 bytes")
