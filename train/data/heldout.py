"""Held-out motion families: clips of named families left out of a training run.

The paper's generalization table (Table 4, right) compares the students on motion families
that the generator, the teacher and the student never saw. Every trainer takes the same
``exclude_families`` field, checked here the same way: each name must be a family of the
training data, the data must label its clips with families, and something must be left.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Annotated

from pydantic import Field, StringConstraints

FamilyName = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1)]
ExcludeFamilies = Annotated[
    tuple[FamilyName, ...],
    Field(
        description="Motion families left out of training (held-out generalization): their "
        "clips are dropped from the training splits; the test split keeps them."
    ),
]
OnlyFamilies = Annotated[
    tuple[FamilyName, ...],
    Field(
        description="Comma-separated motion families: only their clips are tracked (e.g. the "
        "held-out ones, with --split all: a student trained with --exclude-families saw none "
        "of their clips); empty: every family."
    ),
]


class FamilyError(ValueError):
    """An exclusion that cannot be applied; the message names the data and the families."""


def parse_families(text: str | None) -> tuple[str, ...]:
    """``"backflip, spin"`` -> ``("backflip", "spin")`` (CLI lists)."""
    return tuple(f.strip() for f in (text or "").split(",") if f.strip())


def require_present(wanted: set[str], present: set[str], where: str, purpose: str = "") -> None:
    """``FamilyError`` naming the data and the families it has, unless each of ``wanted`` has
    clips there (``purpose``: what they were wanted for, e.g. " to exclude")."""
    unknown = sorted(wanted - present)
    if unknown:
        raise FamilyError(
            f"{where}: no clips of the families {unknown}{purpose} "
            f"(families present: {', '.join(sorted(present))})"
        )


def check_exclusion(exclude: Iterable[str], families: Iterable[str | None], where: str) -> None:
    """Raise ``FamilyError`` unless dropping ``exclude`` from clips of ``families`` is valid."""
    exclude, fams = set(exclude), list(families)
    if not exclude:
        return
    if any(f is None for f in fams):
        raise FamilyError(f"{where}: its clips carry no family labels; cannot exclude families")
    present = set(fams)
    require_present(exclude, present, where, " to exclude")
    if present <= exclude:
        raise FamilyError(f"{where}: excluding {sorted(exclude)} leaves no clips to train on")


TRANSITION = "transition"  # rgd-synth's family of two-part clips


def shown_families(meta: dict) -> tuple[str, ...]:
    """Every family a clip shows: its own and, for an rgd-synth transition (one motion, a
    pause, another), both parts' (``params.first``, ``params.second``). A held-out family
    leaves with the transitions into and out of it, or "jump forward, then spin" would
    teach a spin to a run that holds spins out."""
    own = meta.get("family")
    if own != TRANSITION:
        return (own,) if own else ()
    params = meta.get("params") or {}
    return (own, *(params[k] for k in ("first", "second") if params.get(k)))


def kept(items: list, family_of, exclude: Iterable[str], where: str, shown_of=None) -> list:
    """``items`` without those whose family, or any family they show (``shown_of``: item ->
    families, default its own), is in ``exclude`` (validated first)."""
    exclude = set(exclude)
    if not exclude:
        return items
    check_exclusion(exclude, (family_of(it) for it in items), where)
    shown_of = shown_of or (lambda it: (family_of(it),))
    return [it for it in items if exclude.isdisjoint(shown_of(it))]


def only(items: list, family_of, families: Iterable[str], where: str) -> list:
    """``items`` of the ``families`` alone (all if none given); ``FamilyError`` naming the
    data if one of them has no clips there (a misspelt family is not an empty table)."""
    families = set(families)
    if not families:
        return items
    fams = [family_of(it) for it in items]
    require_present(families, {f for f in fams if f}, where)
    return [it for it, f in zip(items, fams, strict=True) if f in families]
