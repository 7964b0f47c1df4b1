"""Reading the project's YAML files (vehicles, vehicle descriptions, diagnosis settings) safely.

One reader for every configuration file, so that every bad file gets one line that names it:

* a path that is missing, a folder, or not a regular file;
* a file that is not text (binary junk: the UTF-8 decode fails) or too large for a
  configuration file (``MAX_BYTES``);
* YAML that does not parse, or that nests so deep that the parser recurses out
  (5 MB of ``{``);
* numbers written in exponent form without a dot (``5e-7``), which PyYAML's YAML 1.1
  resolver reads as strings: here they are floats, as in YAML 1.2 and JSON.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

#: Larger files are refused: no configuration of this project comes near it.
MAX_BYTES = 1_000_000


class ConfigFileError(ValueError):
    """A configuration file cannot be read; the message names the file and what is wrong."""


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``5e-7``, ``1E+3`` and ``-2e5`` as floats (YAML 1.2 core schema)."""


_FLOAT_12 = re.compile(r"""^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)(?:[eE][-+]?[0-9]+)$""")
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_12, list("-+0123456789."))


def load_yaml_text(text: str, where: str) -> Any:
    """Parse ``text`` (from ``where``, for messages) with the project's loader."""
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except RecursionError:
        raise ConfigFileError(f"{where}: nested too deeply to be a configuration file") from None
    except yaml.YAMLError as exc:
        first = " ".join(str(exc).split())
        raise ConfigFileError(f"{where}: not valid YAML: {first}") from None


def read_yaml_file(path: str | Path, what: str = "file") -> Any:
    """Read and parse a YAML file; every failure is a :class:`ConfigFileError` naming ``path``.

    Parameters
    ----------
    path : str or Path
    what : str
        What the file is, for messages ("vehicle file", "mapping file").
    """
    p = Path(path)
    if not p.exists():
        raise ConfigFileError(f"{p}: {what} not found")
    if p.is_dir():
        raise ConfigFileError(f"{p}: is a folder, not a {what}")
    if not p.is_file():
        raise ConfigFileError(f"{p}: not a regular file")
    size = p.stat().st_size
    if size > MAX_BYTES:
        raise ConfigFileError(f"{p}: {size} bytes, too large for a {what} (limit {MAX_BYTES})")
    try:
        text = p.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigFileError(f"{p}: not a text {what} (byte {exc.start} is not UTF-8)") from None
    except OSError as exc:
        raise ConfigFileError(f"{p}: cannot be read: {exc.strerror}") from None
    if "\x00" in text:
        raise ConfigFileError(f"{p}: not a text {what} (it holds NUL bytes)")
    return load_yaml_text(text, str(p))
