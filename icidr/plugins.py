"""What the parts declare to the core through entry points (pyproject.toml), read with
:mod:`importlib.metadata` so that the core imports no part by name:

* ``icidr.commands`` -- each part's ``register(subparsers)`` (:mod:`icidr.cli`);
* ``icidr.choices`` -- a case key whose allowed values a part keeps in a registry, named
  ``section.key``, pointing at a function returning ``{value: what it is}``
  (``continuum.scheme`` = :func:`continuum.grids.scheme_choices`), read by
  :class:`icidr.case.Registered`.

An entry point whose part is not installed is skipped; one whose part is there but fails
to import is an error.
"""

from __future__ import annotations

from importlib import metadata

COMMANDS = "icidr.commands"
CHOICES = "icidr.choices"


def load(group: str, name: str | None = None) -> list[tuple[str, object]]:
    """(name, object) of the entry points of ``group`` (only ``name``'s if given), in the
    metadata's order; a part whose module is not importable is skipped."""
    found = []
    for ep in metadata.entry_points(group=group):
        if name is not None and ep.name != name:
            continue
        try:
            found.append((ep.name, ep.load()))
        except ModuleNotFoundError as e:  # the part itself missing, not one of its imports
            if e.name is None or not (ep.module + ".").startswith(e.name + "."):
                raise
    return found
