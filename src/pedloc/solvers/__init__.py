"""Localisation methods: one module each, one registry entry each, one result type."""

from __future__ import annotations

from ..errors import ConfigError, UsageError
from .base import STATUSES, CheckedMethod, Estimate, Method, check_estimate, make_estimate
from .fused import FusedMethod, FusedOptions
from .paper import PaperMethod, PaperOptions

__all__ = [
    "DEFAULT_METHOD",
    "METHODS",
    "STATUSES",
    "CheckedMethod",
    "Estimate",
    "FusedMethod",
    "FusedOptions",
    "Method",
    "PaperMethod",
    "PaperOptions",
    "check_estimate",
    "get_method",
    "make_estimate",
]

#: The registered methods, each behind the front door that checks its arguments and results.
METHODS: dict[str, Method] = {
    "paper": CheckedMethod(PaperMethod(), PaperOptions),
    "fused": CheckedMethod(FusedMethod(), FusedOptions),
}

#: The method used when none is named.
DEFAULT_METHOD = "fused"


def get_method(name: str) -> Method:
    """The registered method called `name`.

    Raises
    ------
    ConfigError
        For an unknown name, listing the known ones.
    """
    if not isinstance(name, str):
        raise UsageError(f"method: expected a method name (one of {', '.join(sorted(METHODS))}), "
                         f"found {'None' if name is None else type(name).__name__}")
    try:
        return METHODS[name]
    except KeyError:
        raise ConfigError(
            f"method: unknown method {name!r}, expected one of {', '.join(sorted(METHODS))}"
        ) from None
