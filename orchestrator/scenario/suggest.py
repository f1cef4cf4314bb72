"""Did-you-mean: which known name an unknown one is plausibly a slip for.

Used for the scenario's unknown keys and for FMU variable names (:mod:`orchestrator.fmi`).
Names are compared word by word (``panto.k_frame`` is ``panto``, ``k``, ``frame``), so
separators and case do not count; a changed letter in a word of one or two letters makes
another name, since in short symbols one letter is the meaning (``k1`` and ``k2``).
"""

from __future__ import annotations

import functools
import re


def _tokens(name: str) -> list[str]:
    """``'panto.k_frame'`` -> ``['panto', 'k', 'frame']``; camelCase and digit runs split too,
    all lower case, so separators and case do not count as differences."""
    return list(_tokens_of(name))


@functools.lru_cache(maxsize=4096)  # the known names recur for every unknown key
def _tokens_of(name: str) -> tuple[str, ...]:
    out: list[str] = []
    for part in re.split(r"[._\-\s/:\[\]]+", name):
        out += [t.lower() for t in re.findall(r"[A-Z]+(?![a-z])|[A-Z]?[a-z]+|[0-9]+", part)]
    return tuple(out)


def _edit_distance(a: str, b: str) -> int:
    """Optimal-string-alignment distance (insert, delete, substitute, swap neighbours)."""
    d = [[i + j if i * j == 0 else 0 for j in range(len(b) + 1)] for i in range(len(a) + 1)]
    for i in range(1, len(a) + 1):
        for j in range(1, len(b) + 1):
            d[i][j] = min(d[i - 1][j] + 1, d[i][j - 1] + 1,
                          d[i - 1][j - 1] + (a[i - 1] != b[j - 1]))
            if i > 1 and j > 1 and a[i - 1] == b[j - 2] and a[i - 2] == b[j - 1]:
                d[i][j] = min(d[i][j], d[i - 2][j - 2] + 1)
    return d[-1][-1]


def _token_typo(a: str, b: str) -> int | None:
    """Cost of ``a`` being a slip for the word ``b`` (None: a different word). A missing or
    extra letter, or an abbreviation (``v`` for ``vel``), counts at any length; a changed or
    swapped letter only in words of three letters or more, since in short symbols one letter
    is the meaning (``k`` and ``m``, ``k1`` and ``k2`` are different quantities)."""
    if a == b:
        return 0
    if b.startswith(a) or a.startswith(b):
        return 1
    d = _edit_distance(a, b)
    if d == 1 and (len(a) != len(b) or min(len(a), len(b)) >= 3):
        return 1
    if d == 2 and min(len(a), len(b)) >= 7:
        return 2
    return None


def _name_cost(name: str, cand: str) -> int | None:
    """How far ``name`` is from ``cand`` as a slip (None: not a slip). Word by word: one
    word mistyped, or one word left out or added (``span`` for ``span_m``, a unit suffix of
    up to two words at the end)."""
    a, b = _tokens(name), _tokens(cand)
    if not a or not b:
        return None
    if a == b:
        return 0
    if len(a) == len(b):
        diff = [i for i in range(len(a)) if a[i] != b[i]]
        return _token_typo(a[diff[0]], b[diff[0]]) if len(diff) == 1 else None
    short, long_ = (a, b) if len(a) < len(b) else (b, a)
    extra = len(long_) - len(short)
    if long_[:len(short)] == short and extra <= 2:
        return extra  # a unit suffix left out or added
    if extra == 1:
        for i in range(len(long_)):
            if long_[:i] + long_[i + 1:] == short:
                return 1
    return None


def close_matches(name: str, candidates, n: int = 1) -> list[str]:
    """The candidates ``name`` is plausibly a slip for, best first (at most ``n``). Only close
    matches: a name that merely shares a prefix or a suffix gets none."""
    scored = []
    for c in candidates:
        cost = _name_cost(name, c)
        if cost is not None and c != name:
            scored.append((cost, _edit_distance(name.lower(), c.lower()), c))
    return [c for *_, c in sorted(scored)[:n]]

