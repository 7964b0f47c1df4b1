"""Objects named by import path ``package.module:attribute`` (plug-ins, controller factories)."""
from __future__ import annotations

import importlib
from typing import Any


def import_callable(spec: Any, kind: str, error: type[Exception] = ValueError, placeholder: str = "callable") -> Any:
    """Import and return the callable named ``spec``; ``error`` names the spec and what is wrong.

    ``kind`` starts the message (e.g. ``"extra physics"``), ``placeholder`` is the word in
    the expected form ``'package.module:<placeholder>'``.
    """
    if not isinstance(spec, str) or spec.count(":") != 1 or not all(spec.split(":")):
        raise error(f"{kind} {spec!r}: expected 'package.module:{placeholder}'")
    mod_name, attr = spec.split(":")
    try:
        module = importlib.import_module(mod_name)
    except Exception as exc:  # noqa: BLE001 - any import failure is reported with the name
        raise error(f"{kind} {spec!r}: cannot import module {mod_name!r}: {exc}") from exc
    obj: Any = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise error(f"{kind} {spec!r}: module {mod_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise error(f"{kind} {spec!r}: {attr!r} is not callable")
    return obj
