"""Old spellings kept working for one release, with a DeprecationWarning."""

from __future__ import annotations

import warnings
from typing import Any

from .errors import ParameterError

__all__ = ["renamed_keyword"]


def renamed_keyword(owner: str, new: str, new_value: Any, old: str, old_value: Any, *,
                    new_default: Any, stacklevel: int = 3) -> Any:
    """The value of keyword ``new``, or of its deprecated name ``old`` (which warns).

    ``old_value`` is None when the old keyword was not given; giving both (``new``
    away from ``new_default``) is a :class:`~forcekit.ParameterError`.
    """
    if old_value is None:
        return new_value
    if new_value is not new_default and new_value != new_default:
        raise ParameterError(f"{owner}({new}={new_value!r}, {old}={old_value!r}): expected only "
                             f"{new} ({old} is its deprecated name)")
    warnings.warn(f"{owner}({old}=...) is deprecated: use {new}", DeprecationWarning,
                  stacklevel=stacklevel)
    return old_value
