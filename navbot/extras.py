"""Optional dependencies by use: ``pip install navbot`` is NavBrain and the learners.

The worlds on pymunk, the pygame views, the plots and the Gymnasium adapter each need an
extra (``pip install 'navbot[worlds]'``, ``[render]``, ``[plots]``, ``[gym]``; ``[all]`` is
everything). ``require`` imports such a module or raises ``MissingExtra`` naming the extra.
"""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["EXTRAS", "MissingExtra", "require"]

#: top-level module -> the extra that installs it
EXTRAS = {
    "pymunk": "worlds",
    "pygame": "render",
    "matplotlib": "plots",
    "gymnasium": "gym",
    "ray": "ray",
}


class MissingExtra(ImportError):
    """An optional dependency is not installed; the message names the extra to install."""


def require(module: str, what: str) -> ModuleType:
    """Import ``module`` for ``what`` (e.g. "the hill world"), or raise ``MissingExtra``."""
    top = module.split(".")[0]
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name != top:
            raise  # something else is missing inside an installed package
        extra = EXTRAS.get(top, "all")
        raise MissingExtra(
            f"{what} needs {top!r}, which is not installed: "
            f"pip install 'navbot[{extra}]' (or 'navbot[all]')",
            name=top,
        ) from None
