"""A command line generated from a dataclass of arguments (CleanRL's habit, without tyro).

One declaration gives the Python API and the CLI: each field becomes ``--field-name``, with the
field's type, its default and the help text of :func:`arg`'s ``help``; a ``bool`` field becomes a
``--flag / --no-flag`` pair. Nothing is repeated by hand::

    @dataclass
    class Args:
        seed: int = arg(0, "seed of everything")
        resume: bool = arg(False, "continue from the last checkpoint")

    args = parse(Args, ["--seed", "3", "--resume"])   # Args(seed=3, resume=True)

Supported field types: ``bool``, ``int``, ``float``, ``str``, ``pathlib.Path`` and unions of them
with ``None`` (or with other types the Python API accepts, e.g. a mapping: the CLI takes the first
of the supported ones). Unknown or abbreviated flags are errors. A ``ValueError`` raised by the
dataclass's ``__post_init__`` is reported as a usage error (exit status 2).
"""

from __future__ import annotations

import argparse
import dataclasses
import types
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")
_CLI_TYPES = (bool, int, float, str, Path)


def arg(default: Any, help: str, *, choices: Sequence[Any] | None = None) -> Any:
    """A dataclass field with its CLI help (and optional choices)."""
    return dataclasses.field(default=default, metadata={"help": help, "choices": choices})


def _cli_type(hint: Any, name: str) -> type:
    if hint in _CLI_TYPES:
        return hint
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        for option in typing.get_args(hint):
            if option in _CLI_TYPES:
                return option
    raise TypeError(f"field {name!r}: no command-line type for {hint!r}")


def flag(name: str) -> str:
    """The option string of a field: ``total_timesteps`` -> ``--total-timesteps``."""
    return "--" + name.replace("_", "-")


class _DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each option's default, except ``None`` (whose meaning the help text gives)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None:
            return action.help
        return super()._get_help_string(action)


def build_parser(cls: type, **parser_kwargs: Any) -> argparse.ArgumentParser:
    """An ``argparse`` parser with one option per (init) field of the dataclass ``cls``."""
    parser_kwargs.setdefault("formatter_class", _DefaultsFormatter)
    parser_kwargs.setdefault("allow_abbrev", False)  # a misspelt flag is an error, not a prefix
    parser = argparse.ArgumentParser(**parser_kwargs)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        kind = _cli_type(hints[f.name], f.name)
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        default = (
            None
            if required
            else f.default
            if f.default is not dataclasses.MISSING
            else f.default_factory()
        )
        kwargs: dict[str, Any] = {"dest": f.name, "help": f.metadata.get("help", "")}
        if required:
            kwargs["required"] = True
        else:
            kwargs["default"] = default
        if kind is bool:
            kwargs["action"] = argparse.BooleanOptionalAction
        else:
            kwargs["type"] = kind
            kwargs["metavar"] = kind.__name__.upper()
            if f.metadata.get("choices") is not None:
                kwargs["choices"] = list(f.metadata["choices"])
                kwargs.pop("metavar")
        parser.add_argument(flag(f.name), **kwargs)
    return parser


def parse(cls: type[T], argv: Sequence[str] | None = None, **parser_kwargs: Any) -> T:
    """Parse ``argv`` into an instance of the dataclass ``cls`` (``SystemExit(2)`` on bad usage)."""
    parser = build_parser(cls, **parser_kwargs)
    namespace = parser.parse_args(None if argv is None else list(argv))
    try:
        return cls(**vars(namespace))
    except ValueError as exc:
        parser.error(str(exc))
        raise  # unreachable: parser.error exits
