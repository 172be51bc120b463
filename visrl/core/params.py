"""Notebook parameters declared once: a frozen dataclass per notebook, validated where they enter.

A notebook's ``parameters`` cell (the one papermill overrides) holds one plain assignment per field (a test keeps the
two equal); the next cell is ``P = Chapter04.resolve(globals())``. A field is declared with its check and, for
``mode``/``derived``, a default that depends on the mode or on the fields before it (``None`` in the cell means that
default); the docstring under each field is the documentation a reader sees (CleanRL style)."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import os
import textwrap
from collections.abc import Callable, Iterable, MutableMapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import SimpleNamespace
from typing import Any, ClassVar

import pandas as pd

from visrl.core.notebook import PRINT_WIDTH, PROJECT_ROOT, resolve_outputs, resolve_quick
from visrl.core.validation import check_bool, check_choice, check_int, check_range

# A check is a callable (name, value, params) -> value that raises ValueError naming ``name``;
# ``params`` are the fields resolved so far, for bounds that follow them.


@dataclass(frozen=True)
class Int:
    """An integer in [min, max] (either bound optional; ``max`` may follow the other fields)."""

    min: int | None = None
    max: int | Callable[[Any], int] | None = None

    def __call__(self, name: str, value: Any, params: Any = None) -> int:
        hi = self.max(params) if callable(self.max) else self.max
        return check_int(name, value, min_value=self.min, max_value=hi)


@dataclass(frozen=True)
class Real:
    lo: float | None = None
    hi: float | None = None

    def __call__(self, name: str, value: Any, params: Any = None) -> float:
        return check_range(name, value, self.lo, self.hi)


@dataclass(frozen=True)
class Choice:
    options: tuple

    def __call__(self, name: str, value: Any, params: Any = None) -> Any:
        return check_choice(name, value, self.options)


@dataclass(frozen=True)
class Bool:
    allow_none: bool = False

    def __call__(self, name: str, value: Any, params: Any = None) -> bool | None:
        return check_bool(name, value, allow_none=self.allow_none)


@dataclass(frozen=True)
class Seq:
    """A list or tuple whose every item passes ``item``; ``length`` fixes its length, ``min_length`` bounds it."""

    item: Callable
    length: int | None = None
    min_length: int = 1

    def __call__(self, name: str, value: Any, params: Any = None) -> list:
        if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
            raise ValueError(f"{name} must be a list; got {value!r}")
        items = list(value)
        if self.length is not None and len(items) != self.length:
            raise ValueError(f"{name} must be a list of {self.length} items; got {value!r}")
        if len(items) < self.min_length:
            raise ValueError(f"{name} must be a list of at least {self.min_length} items; got {value!r}")
        return [self.item(f"{name}[{i}]", v, params) for i, v in enumerate(items)]


@dataclass(frozen=True)
class OptionalPath:
    def __call__(self, name: str, value: Any, params: Any = None) -> Any:
        if value is None or isinstance(value, (str, Path)):
            return value
        raise ValueError(f"{name} must be None or a path; got {value!r}")


def mode(*, full: Any, quick: Any, check: Callable | None = None) -> Any:
    """A parameter whose default (``None``) is ``full`` or ``quick`` (either may be a callable of the earlier fields)."""
    return field(default=None, metadata={"full": full, "quick": quick, "check": check})


def derived(rule: Callable[[Any], Any], *, check: Callable | None = None) -> Any:
    """A parameter whose default (``None``) is ``rule(params)``, computed from the fields before it."""
    return field(default=None, metadata={"full": rule, "quick": rule, "check": check})


def plain(default: Any, *, check: Callable | None = None) -> Any:
    if isinstance(default, (list, dict, set)):
        return field(default_factory=lambda: type(default)(default), metadata={"check": check})
    return field(default=default, metadata={"check": check})


@dataclass(frozen=True)
class NotebookParams:
    """Base of every notebook's parameter dataclass: the common fields and :meth:`resolve`."""

    quick: bool | None = field(default=None, metadata={"check": Bool(allow_none=True)})
    """None: quick if the CI or VISRL_QUICK environment variable is set; True/False forces the mode"""
    seed: int = field(default=0, metadata={"check": Int(min=0)})
    """master seed; every run gets its own SeedSequence stream (visrl.core.seeding)"""
    figures_dir: str | None = field(default=None, metadata={"check": OptionalPath()})
    """None: build/notebooks/interactive/<notebook>-<mode>/figures; figures/ is the reference run's"""
    findings_path: str | None = field(default=None, metadata={"check": OptionalPath()})
    """where the findings JSON goes; None: build/notebooks/interactive/<notebook>-<mode>/"""

    notebook: ClassVar[str] = ""

    @classmethod
    def resolve(cls, namespace: MutableMapping[str, Any]):
        """Read each field from the parameters cell, fill in defaults, check each value, write them to ``namespace``."""
        if missing := [f.name for f in fields(cls) if f.name not in namespace]:
            raise ValueError(f"the parameters cell does not define {', '.join(missing)} (fields of {cls.__name__})")
        values: dict[str, Any] = {}
        for f in fields(cls):
            given = namespace[f.name]
            if f.name == "quick":
                value = resolve_quick(given)
            elif given is None and "full" in f.metadata:
                rule = f.metadata["quick" if values["quick"] else "full"]
                value = rule(SimpleNamespace(**values)) if callable(rule) else rule
            else:
                value = given
            check = f.metadata.get("check")
            if check is not None and not (value is None and f.default is None and "full" not in f.metadata):
                value = check(f.name, value, SimpleNamespace(**values))
            values[f.name] = value
        values["figures_dir"], values["findings_path"] = resolve_outputs(
            cls.notebook or cls.__name__, values["quick"], values["figures_dir"], values["findings_path"]
        )
        params = cls(**values)  # first: a subclass' own checks may refuse the values
        namespace.update(values)
        return params

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def field_docs(cls) -> dict[str, str]:
        docs: dict[str, str] = {}
        for klass in reversed(cls.__mro__):
            if not dataclasses.is_dataclass(klass):
                continue
            try:
                tree = ast.parse(inspect.getsource(klass).lstrip())
            except (OSError, TypeError, SyntaxError):
                continue
            body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
            for node, nxt in zip(body, body[1:] + [None]):
                if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                    if isinstance(nxt, ast.Expr) and isinstance(getattr(nxt, "value", None), ast.Constant):
                        docs[node.target.id] = str(nxt.value.value).strip()
        return docs

    def describe(self) -> pd.DataFrame:
        """Every parameter's resolved value and meaning (a path inside the project relative to it)."""
        docs = self.field_docs()
        rows = [{"parameter": k, "value": _shown(v), "meaning": docs.get(k, "")} for k, v in self.as_dict().items()]
        return pd.DataFrame(rows).set_index("parameter")

    def show(self) -> None:
        """Print :meth:`describe` as wrapped lines (as a table its meanings are wider than the page)."""
        for name, row in self.describe().iterrows():
            line = f"- {name} = {row['value']}" + (f": {row['meaning']}" if row["meaning"] else "")
            print(textwrap.fill(line, PRINT_WIDTH, subsequent_indent="    ", break_long_words=False))


def _shown(value) -> str:
    path = Path(value) if isinstance(value, str | os.PathLike) else None  # a path inside the project: relative to it
    return repr(str(path.relative_to(PROJECT_ROOT)) if path and path.is_relative_to(PROJECT_ROOT) else value)
