"""A setting documented once: its doc is the dataclass field's metadata.

    @documented
    @dataclass(frozen=True)
    class LimitsSection:
        \"\"\"When an episode ends without reaching its goal.\"\"\"
        stuck_radius: float = setting(1.0, "[m] ...")

`field_docs(cls)` reads the docs back (`run --print-config` writes each as the key's comment);
`documented` appends them to the class docstring as an "Attributes:" section, so `help(cls)` and
an editor's hover show them too. A doc says what the setting does, its unit and choices, and may
cite docs/ARCHITECTURE.md or the paper; what it bought in past runs belongs in docs/RESULTS.md.
"""
from __future__ import annotations

import dataclasses
import inspect
import textwrap
from collections.abc import Callable
from typing import Any, TypeVar, overload

DOC = "doc"                  # the metadata key of a field's documentation
T = TypeVar("T")


@overload
def setting(default: T, doc: str) -> T: ...
@overload
def setting(*, default_factory: Callable[[], T], doc: str) -> T: ...


def setting(default: Any = dataclasses.MISSING, doc: str = "", *, default_factory: Any = dataclasses.MISSING) -> Any:
    """A dataclass field with its default and its documentation (`doc`, one paragraph)."""
    return dataclasses.field(default=default, default_factory=default_factory, metadata={DOC: " ".join(doc.split())})


def field_docs(cls) -> dict[str, str]:
    """Each field's documentation ("" where it has none), in declaration order."""
    return {f.name: f.metadata.get(DOC, "") for f in dataclasses.fields(cls)}


def _generated(cls) -> bool:
    """Whether `cls.__doc__` is the signature @dataclass writes for a class without a docstring."""
    try:
        return cls.__doc__ == cls.__name__ + str(inspect.signature(cls)).replace(" -> None", "")
    except (TypeError, ValueError):
        return False


def documented(cls):
    """Class decorator (above @dataclass): the docstring gains an "Attributes:" section, one entry
    per field: its doc and its default, for help() and editors."""
    head = "" if cls.__doc__ is None or _generated(cls) else inspect.cleandoc(cls.__doc__)
    lines = ["Attributes:"]
    for f in dataclasses.fields(cls):
        default = (f.default if f.default is not dataclasses.MISSING else
                   f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
        shown = type(default).__name__ + "()" if dataclasses.is_dataclass(default) else repr(default)
        text = f"{f.name}: {f.metadata.get(DOC) or '(undocumented)'} (default: {shown})"
        lines += textwrap.wrap(text, 96, initial_indent="    ", subsequent_indent="        ", break_on_hyphens=False)
    cls.__doc__ = (head + "\n\n" if head else "") + "\n".join(lines)
    return cls


__all__ = ["setting", "documented", "field_docs", "DOC"]
