"""Close-match hints for error messages about unknown names.

>>> did_you_mean("platfrom.m", ["platform.m", "cable.rho"])
'; did you mean platform.m?'
>>> did_you_mean("xyz", ["platform.m"])
''
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = ["did_you_mean"]


def did_you_mean(name: str, candidates: Iterable[str], n: int = 3,
                 template: str = "; did you mean {}?") -> str:
    """The hint to append to a message about the unknown ``name``: up to ``n`` close matches
    among ``candidates`` (``difflib.get_close_matches``, best first, joined by ", ") in
    ``template``, or ``""`` when nothing is close."""
    close = difflib.get_close_matches(name, list(candidates), n=n)
    return template.format(", ".join(close)) if close else ""
