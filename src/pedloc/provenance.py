"""What made a result: pedloc's version, the method and its options, the config's hash.

``summary.json`` and ``pedloc fit --json`` carry :func:`provenance` under the key
``"provenance"``, so that a table or an estimate can be traced to the code and the
configuration that produced it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ._version import __version__
from .config import Config

__all__ = ["canonical_config", "config_sha256", "provenance"]


def _canonical(value: Any) -> Any:
    """`value` as JSON-ready data, the same for equal configs (floats by ``repr``)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _canonical(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_canonical(v) for v in value]
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return repr(float(value)) if not math.isfinite(value) else float(value)
    if isinstance(value, Path):
        return value.as_posix()
    if isinstance(value, np.ndarray):  # an option given as an array (gravity_w): its numbers
        return _canonical(value.tolist())
    try:  # numpy scalars and the like
        return _canonical(value.item())
    except AttributeError:
        return str(value)


def canonical_config(config: Config) -> str:
    """The effective configuration as canonical JSON: every section and key (defaults
    included), keys sorted, no whitespace; the file it was read from is left out, so the
    same settings hash the same wherever they live."""
    data = _canonical(config)
    data.pop("path", None)
    return json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)


def config_sha256(config: Config) -> str:
    """sha256 (hex) of :func:`canonical_config`."""
    return hashlib.sha256(canonical_config(config).encode("utf-8")).hexdigest()


def provenance(*, method: str, options: Mapping[str, Any], config: Config) -> dict[str, Any]:
    """The ``"provenance"`` record of a result.

    Parameters
    ----------
    method : str
        The method's registry name.
    options : mapping
        The method options given (options not given have this version's defaults).
    config : Config
        The effective configuration (after command-line overrides).

    Returns
    -------
    dict
        ``pedloc_version``, ``method``, ``options``, ``config_sha256``.
    """
    return {"pedloc_version": __version__, "method": method,
            "options": _canonical(dict(options)), "config_sha256": config_sha256(config)}
