"""The priority between intentions (paper §4.2.5): one parser for every command and file.

A priority is the list of the knowledge's intentions, highest first, each exactly once. The intentions come
from the compiled knowledge (:attr:`kgcop.runtime.compiled.Knowledge.intentions`): the four of the paper
(``NoDamage``, ``CompleteTask``, ``Safety``, ``Progress``) plus any an application file declares
(``:Careful a kg:Intention``). A name may be written as the intention's id or, when that is unambiguous,
its local name (``Careful`` for ``ex:Careful``).
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from kgcop.errors import InvalidInput

#: longest priority list read (items); a longer one is refused before it is looked at
MAX_ITEMS = 64


def _local(name: str) -> str:
    return name.rsplit("#", 1)[-1].rsplit("/", 1)[-1].rsplit(":", 1)[-1]


def parse_priority(value: str | Sequence[Any], intentions: Sequence[str], *, where: str = "--priority",
                   file: str | None = None, example: Sequence[str] | None = None) -> tuple[str, ...]:
    """The priority ``value`` (``"NoDamage,CompleteTask,Safety,Progress"`` or a list of names) as a tuple of
    intention ids, highest first, checked against ``intentions``.

    Raises :class:`~kgcop.errors.InvalidInput` (exit 1) naming ``where`` (an option or a YAML path) and
    ``file`` when a name is not an intention, an intention is missing or listed twice, or the value is
    not a list of names. ``example`` is the priority shown in the fix (default: ``intentions`` in order).
    """
    known = tuple(intentions)
    shown = tuple(example) if example is not None and set(example) == set(known) else known
    example = ",".join(shown) if where.startswith("--") else "[" + ", ".join(shown) + "]"
    if isinstance(value, str):
        if len(value) > MAX_ITEMS * 64:
            raise InvalidInput(f"the priority is {len(value)} characters long; it lists the "
                               f"{len(known)} intentions", file=file, node=where, fix=f"e.g. {example}")
        items: list[Any] = [t.strip() for t in value.split(",")]
        if items == [""]:
            items = []
    elif isinstance(value, Sequence):
        items = list(value[:MAX_ITEMS + 1])
    else:
        raise InvalidInput(f"the priority must be a list of intentions, got {type(value).__name__}",
                           file=file, node=where, fix=f"e.g. {example}")
    if len(items) > MAX_ITEMS:
        raise InvalidInput(f"the priority lists {len(value)} items; the knowledge has "
                           f"{len(known)} intentions", file=file, node=where, fix=f"list each once, e.g. {example}")
    by_local: dict[str, list[str]] = {}
    for k in known:
        by_local.setdefault(_local(k), []).append(k)
    out: list[str] = []

    def at(exc: InvalidInput, i: int) -> InvalidInput:
        exc.field = (i,)  # type: ignore[attr-defined]   # the item's index, for callers that locate it
        return exc

    for i, item in enumerate(items):
        if not isinstance(item, str) or not item:
            raise at(InvalidInput(f"{item!r} is not an intention name", file=file, node=where,
                                  fix=f"e.g. {example}"), i)
        if item in known:
            out.append(item)
            continue
        cands = by_local.get(_local(item), [])
        if len(cands) == 1:
            out.append(cands[0])
            continue
        shown = item if len(item) <= 60 else item[:57] + "..."
        if len(cands) > 1:
            raise at(InvalidInput(f"intention {shown!r} is ambiguous ({', '.join(cands)})", file=file,
                                  node=where, fix="write the intention's full id"), i)
        import difflib
        near = difflib.get_close_matches(item[:200], list(known), n=1, cutoff=0.6)
        raise at(InvalidInput(f"{shown!r} is not an intention" + (f"; did you mean '{near[0]}'?" if near else ""),
                              file=file, node=where, fix=f"use the intentions {', '.join(known)} (or declare "
                                                         f"it in an application file: :{_local(item)[:60]} a kg:Intention)"), i)
    twice = sorted({i for i in out if out.count(i) > 1})
    if twice:
        raise InvalidInput(f"{', '.join(twice)} listed more than once", file=file, node=where,
                           fix="name each intention exactly once, highest first")
    missing = [i for i in known if i not in out]
    if missing:
        raise InvalidInput(f"the priority must name each intention exactly once, highest first; missing: "
                           f"{', '.join(missing)}", file=file, node=where, fix=f"e.g. {example}")
    return tuple(out)


__all__ = ["MAX_ITEMS", "parse_priority"]
