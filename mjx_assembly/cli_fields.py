"""Command-line flags generated from a config dataclass: its fields, types and attribute docstrings.

The docstring under each field of a config dataclass is the one description of that setting, so
train.py's ``--help`` is built from it rather than from a second, hand-kept table that drifts.
Python keeps no attribute docstrings at run time; they are read once from the class source.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import inspect
import json
import re
import sys
import textwrap
import typing
from typing import Any, Collection, Literal


class OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one line on stderr, ``LABEL: error: MESSAGE``, and exit code 2,
    instead of usage + error. ``label`` defaults to ``prog``."""

    def __init__(self, *args: Any, label: str | None = None, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.label = label or self.prog

    def error(self, message: str):  # noqa: D401 - argparse API
        sys.stderr.write(f"{self.label}: error: {message}\n")
        raise SystemExit(2)


@dataclasses.dataclass(frozen=True)
class FieldFlag:
    """One ``--flag`` for one dataclass field."""

    flag: str
    """``--name-with-dashes``."""

    field: str
    """The dataclass field it sets."""

    type: type
    """int, float, bool or str: what the flag's text is parsed as."""

    choices: tuple | None
    """The values a ``Literal`` annotation allows, else None."""

    help: str
    """The field's docstring as one paragraph, with ``field`` references spelt as their flags."""


@functools.lru_cache(maxsize=None)
def attribute_docstrings(cls: type) -> dict[str, str]:
    """``{field: docstring}`` for every annotated class attribute followed by a string literal."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body
    docs = {}
    for node, after in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                and isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant)
                and isinstance(after.value.value, str)):
            docs[node.target.id] = inspect.cleandoc(after.value.value)
    return docs


def flag_name(field: str) -> str:
    return "--" + field.replace("_", "-")


def _flag_type(annotation: Any) -> tuple[type, tuple | None]:
    if typing.get_origin(annotation) is Literal:
        choices = typing.get_args(annotation)
        return type(choices[0]), choices
    if annotation in (int, float, bool, str):
        return annotation, None
    raise TypeError(f"no command-line form for a field of type {annotation!r}")


def _help_text(doc: str, fields: set[str]) -> str:
    text = " ".join(doc.split())
    # ``other_field`` in a docstring means the setting; on the command line that is its flag.
    text = re.sub(r"``(\w+)``", lambda m: flag_name(m[1]) if m[1] in fields else m[1], text)
    return text.replace("%", "%%")  # argparse %-formats help strings


def field_flags(cls: type, only: Collection[str] | None = None, exclude: Collection[str] = (),
                flagged: Collection[str] = ()) -> list[FieldFlag]:
    """A flag per field of ``cls`` (in declaration order; of ``only`` those if given, none of
    ``exclude``) whose type has a command-line form. A ``name`` in a docstring reads as its flag
    for the fields that get one here and for the names in ``flagged`` (other configs' flags)."""
    hints = typing.get_type_hints(cls)
    docs = attribute_docstrings(cls)
    fields = [f for f in dataclasses.fields(cls)
              if (only is None or f.name in only) and f.name not in exclude]
    names = {f.name for f in fields} | set(flagged)
    flags = []
    for f in fields:
        typ, choices = _flag_type(hints[f.name])
        help_text = _help_text(docs.get(f.name, ""), names)
        if typ is bool:
            help_text += " (0 or 1)"
        flags.append(FieldFlag(flag_name(f.name), f.name, typ, choices, help_text))
    return flags


def parse_assignments(parser: OneLineParser, items: list[str], flag: str) -> tuple[tuple[str, object], ...]:
    """``FIELD=VALUE`` items (a repeatable flag such as ``--env``) as ``((field, value), ...)``,
    values parsed as JSON (lists become tuples), else kept as text."""
    out = []
    for item in items:
        if "=" not in item:
            parser.error(f"{flag} expects FIELD=VALUE, got {item!r}")
        key, text = item.split("=", 1)
        # Python spellings too: --env obs_joint_angles=False must not become the truthy "False".
        python_literals = {"True": True, "False": False, "None": None}
        try:
            value = python_literals[text] if text in python_literals else json.loads(text)
        except json.JSONDecodeError:
            value = text
        out.append((key.strip(), tuple(value) if isinstance(value, list) else value))
    return tuple(out)
