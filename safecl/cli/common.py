"""What the subcommands share: the usage error and the comma-list reader."""

from __future__ import annotations


class UsageError(ValueError):
    """A bad command-line value; printed as ``safecl: error: ...`` with exit status 2."""


def comma_list(text: str) -> list[str]:
    """``"a, b,c"`` -> ``["a", "b", "c"]``; an empty item is a usage error."""
    items = [t.strip() for t in text.split(",")]
    if any(not t for t in items):
        raise UsageError(f"malformed comma list {text!r}")
    return items
