"""Read RunConfig from YAML or TOML files, with ``extends`` inheritance and dotted overrides.

A file may name one or more parent files (``extends: ../base.yaml``, relative to itself); the
parents are merged first, then the file's own keys on top (maps merge key by key, any other
value replaces). Errors name the file and the dotted path of every offending field.
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from pdo.config import RunConfig

EXTENDS_KEY = "extends"
_MAX_DEPTH = 16


class ConfigError(ValueError):
    """A config file that cannot be read or does not validate; the message names the fields."""


def _read_mapping(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config ({exc.strerror})") from None
    try:
        if path.suffix in (".yaml", ".yml"):
            data = yaml.safe_load(text)
        elif path.suffix == ".toml":
            data = tomllib.loads(text)
        else:
            raise ConfigError(f"{path}: unknown config format {path.suffix!r}; use .yaml, .yml or .toml")
    except (yaml.YAMLError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: not valid {path.suffix[1:].upper()}: {exc}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping, got {type(data).__name__}")
    return data


def deep_merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """Maps merge recursively; any other override value replaces the base value.

    A map whose ``kind`` differs from the base map's (``archive: {kind: priority}`` over a grid)
    replaces it whole: the fields of one kind mean nothing to another.
    """
    merged = dict(base)
    for key, value in override.items():
        old = merged.get(key)
        if (
            isinstance(value, Mapping)
            and isinstance(old, Mapping)
            and value.get("kind", old.get("kind")) == old.get("kind")
        ):
            merged[key] = deep_merge(old, value)
        else:
            merged[key] = value
    return merged


def resolve_file(path: str | Path, _depth: int = 0) -> dict[str, Any]:
    """The raw mapping of ``path`` with its ``extends`` chain merged in."""
    path = Path(path)
    if _depth > _MAX_DEPTH:
        raise ConfigError(f"{path}: 'extends' nests deeper than {_MAX_DEPTH} (a cycle?)")
    data = _read_mapping(path)
    parents = data.pop(EXTENDS_KEY, [])
    if isinstance(parents, str):
        parents = [parents]
    if not isinstance(parents, list) or not all(isinstance(p, str) for p in parents):
        raise ConfigError(f"{path}: '{EXTENDS_KEY}' must be a path or a list of paths")
    merged: dict[str, Any] = {}
    for parent in parents:
        merged = deep_merge(merged, resolve_file(path.parent / parent, _depth + 1))
    return deep_merge(merged, data)


def apply_overrides(data: Mapping[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """Apply ``a.b.c=value`` strings; values are parsed as YAML scalars/lists (``3``, ``true``, ``[1,2]``)."""
    result = dict(data)
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"override {item!r} must look like section.field=value")
        value = yaml.safe_load(raw)
        patch: Any = value
        for part in reversed(key.strip().split(".")):
            patch = {part: patch}
        result = deep_merge(result, patch)
    return result


def format_validation_error(source: str, error: ValidationError) -> str:
    lines = [f"{source}: invalid config ({error.error_count()} problem(s))"]
    for item in error.errors():
        where = ".".join(str(p) for p in item["loc"]) or "(top level)"
        lines.append(f"  {where}: {item['msg']}")
    return "\n".join(lines)


def config_from_mapping(data: Mapping[str, Any], source: str = "<config>") -> RunConfig:
    try:
        return RunConfig.model_validate(dict(data))
    except ValidationError as exc:
        raise ConfigError(format_validation_error(source, exc)) from None


def load_config(path: str | Path, overrides: Iterable[str] = ()) -> RunConfig:
    """Load, merge ``extends`` parents, apply overrides and validate a run config file."""
    data = apply_overrides(resolve_file(path), overrides)
    return config_from_mapping(data, source=str(path))


def resolve_config(config: RunConfig | str | Path | dict | None = None, overrides: Sequence[str] = ()) -> RunConfig:
    """A RunConfig from a file, a mapping, a RunConfig, or None (the embedded default), with ``--set`` overrides."""
    if isinstance(config, (str, Path)):
        return load_config(config, list(overrides))
    if config is None:
        from pdo.config.defaults import default_config

        config, source = default_config(), "embedded default"
    else:
        source = "mapping" if isinstance(config, dict) else "RunConfig"
    mapping = config.model_dump(mode="json") if isinstance(config, RunConfig) else dict(config)
    return config_from_mapping(apply_overrides(mapping, list(overrides)), source=source)


def dump_config(config: RunConfig) -> str:
    """The fully resolved config as YAML (saved beside every run)."""
    return yaml.safe_dump(config.model_dump(mode="json"), sort_keys=False)


def save_config(config: RunConfig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(dump_config(config))
    return path
