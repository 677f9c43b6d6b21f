"""The command line's run-config arguments, in one place: the config file and ``--set`` overrides.

Every subcommand that takes a run config (``pdo run``, ``pdo train``, ``pdo demo``,
``pdo config show``) adds them with :func:`add_config_arguments` and reads them back with
:func:`config_from_args`. :func:`config_sections` and :func:`commented_yaml` describe a config
from its pydantic fields (the help text of ``pdo run``, the output of ``pdo config show``).
Core module: no role package is imported here at module level.
"""

from __future__ import annotations

import argparse
import textwrap
import types
import typing
from typing import Any

import yaml
from pydantic import BaseModel
from pydantic.fields import FieldInfo

from pdo.config import RunConfig

CONFIG_HELP = "run config file, YAML or TOML"
SET_HELP = "override one config field, e.g. --set budget.env_steps_per_learner=4096 (repeatable)"


def override(text: str) -> str:
    """An argparse ``type`` for ``--set``: refuses a malformed override when the line is parsed."""
    key, sep, _ = text.partition("=")
    if not sep or not key.strip() or any(not part.strip() for part in key.split(".")):
        raise argparse.ArgumentTypeError(f"{text!r} is not SECTION.FIELD=VALUE (e.g. population=3)")
    return text


def add_config_arguments(parser: argparse.ArgumentParser, optional: bool = True, default_help: str | None = None,
                         metavar: str = "CONFIG") -> None:
    """Add the positional config file (optional: absent means the embedded default) and ``--set``."""
    if optional:
        parser.add_argument("config", nargs="?", metavar=metavar,
                            help=f"{CONFIG_HELP} (default: {default_help or 'the embedded default run'})")
    else:
        parser.add_argument("config", metavar=metavar, help=CONFIG_HELP)
    parser.add_argument("--set", dest="overrides", action="append", default=[], type=override,
                        metavar="KEY=VALUE", help=SET_HELP)


def config_from_args(args: argparse.Namespace, default: RunConfig | None = None) -> RunConfig:
    """The validated config the arguments name: the file, else ``default``, else the embedded default
    (``pdo.config.defaults.default_config()``), with the ``--set`` overrides applied.

    Raises :class:`pdo.config.loader.ConfigError` (a ValueError naming the fields) when it does not validate.
    """
    from pdo.config.loader import resolve_config

    source = args.config if args.config else default
    return resolve_config(source, getattr(args, "overrides", []))


# ---------------------------------------------------------------------- describing a config


def _models(annotation: Any) -> list[type[BaseModel]]:
    """The pydantic models a field holds (several for a discriminated union such as ``archive``)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return _models(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType):
        return [m for arg in typing.get_args(annotation) for m in _models(arg)]
    return []


def _own_doc(model: type[BaseModel]) -> str | None:
    doc = model.__dict__.get("__doc__")
    return " ".join(doc.split("\n\n")[0].split()) if doc else None


def describe_field(field: FieldInfo, value: Any = None) -> str | None:
    """A field's description; for a section without one, its model's own docstring."""
    if field.description:
        return " ".join(field.description.split())
    model = type(value) if isinstance(value, BaseModel) else None
    models = [model] if model else _models(field.annotation)
    return _own_doc(models[0]) if len(models) == 1 else None


def config_sections(width: int = 100) -> str:
    """The top-level fields of RunConfig, one entry each with its description and, for a section, its fields."""
    lines = []
    fields = RunConfig.model_fields
    column = max(len(name) for name in fields) + 4
    for name, field in fields.items():
        parts = [describe_field(field) or ""]
        models = _models(field.annotation)
        if len(models) == 1:
            parts.append("Fields: " + ", ".join(models[0].model_fields) + ".")
        elif models:
            kinds = [f"kind {m.model_fields['kind'].default}: " + ", ".join(f for f in m.model_fields if f != "kind")
                     for m in models if "kind" in m.model_fields]
            parts.append("; ".join(kinds) + ".")
        text = " ".join(p for p in parts if p)
        wrapped = textwrap.wrap(text, width=width - column - 2) or [""]
        lines.append(f"  {name:<{column}}{wrapped[0]}")
        lines += [" " * (column + 2) + line for line in wrapped[1:]]
    return "\n".join(lines)


def _leaf_yaml(name: str, value: Any) -> list[str]:
    """``name: value``; a list or mapping in flow style on the same line (``hidden_sizes: [64, 64]``)."""
    if isinstance(value, (list, dict)):
        flow = yaml.safe_dump(value, default_flow_style=True, width=float("inf")).strip()
        return [f"{yaml.safe_dump(name).splitlines()[0]}: {flow}"]
    text = yaml.safe_dump({name: value}, sort_keys=False, default_flow_style=False, width=float("inf"))
    return text.rstrip("\n").splitlines()


def _emit(model: BaseModel, depth: int, width: int, lines: list[str]) -> None:
    pad = "  " * depth
    data = model.model_dump(mode="json")
    for name, field in type(model).model_fields.items():
        value = getattr(model, name)
        description = describe_field(field, value)
        if description:
            lines += [f"{pad}# {line}" for line in textwrap.wrap(description, width=max(40, width - len(pad) - 2))]
        if isinstance(value, BaseModel):
            lines.append(f"{pad}{name}:")
            _emit(value, depth + 1, width, lines)
        else:
            lines += [pad + line for line in _leaf_yaml(name, data[name])]


def commented_yaml(config: BaseModel, header: str | None = None, width: int = 100) -> str:
    """``config`` as YAML (what ``yaml.safe_load`` reads back as ``config.model_dump(mode="json")``),
    each field preceded by its description as a comment."""
    lines = [f"# {line}" for line in textwrap.wrap(header, width=width - 2)] if header else []
    _emit(config, 0, width, lines)
    return "\n".join(lines) + "\n"
