"""The "did you mean" hint of error messages about unknown names."""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = ["did_you_mean"]


def did_you_mean(name: str, candidates: Iterable[str], n: int = 3) -> str:
    """``"; did you mean a, b?"`` for the candidates close to ``name``, or ``""``."""
    close = difflib.get_close_matches(name, list(candidates), n=n)
    return f"; did you mean {', '.join(close)}?" if close else ""
