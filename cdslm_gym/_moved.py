"""Old module paths kept working after the layout by layers: each old module is the new
one (the same module object, so pickles and ``isinstance`` agree), with a
``DeprecationWarning`` that names the new path."""

from __future__ import annotations

import importlib
import sys
import warnings


def alias(old: str, new: str) -> None:
    """Make ``import old`` give module ``new`` (called from the old module's file)."""
    warnings.warn(f"{old} has moved to {new}; import it from there", DeprecationWarning,
                  stacklevel=3)
    sys.modules[old] = importlib.import_module(new)
