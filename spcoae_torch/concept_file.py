"""The concept-map file: its format name and version, and reading and writing its document.

A concept map (``docs/concept_map.md``, schema ``docs/concept_map.schema.json``) is written by
a run (:mod:`spcoae_torch.exploration.learned`) and read by
:class:`spcoae_torch.concepts.ConceptMap`; both go through this module, which knows only the
file (YAML, or the same document as JSON), not what is in it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from spcoae_torch.errors import UserError

#: The ``format`` field of every concept-map file.
FORMAT = "spcoae-concept-map"
#: The version of the format this module reads and writes.
VERSION = 1
#: libyaml's safe loader and dumper where PyYAML has them (a weighted map of a hundred
#: particles loads in a second instead of fifteen), else PyYAML's own.
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


class ConceptMapError(UserError, ValueError):
    """A concept-map file or document that cannot be read; the message names the field."""


def read_document(path: str | Path) -> Any:
    """The document of a concept-map file: YAML, or JSON for a ``.json`` file (which reads
    about ten times faster: a weighted map of a hundred particles).

    Raises:
        ConceptMapError: a file that is missing, unreadable, or not YAML (JSON).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConceptMapError(f"{path}: no such concept-map file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ConceptMapError(f"{path}: cannot be read: {error}") from None
    json_file = path.suffix.lower() == ".json"
    try:
        return json.loads(text) if json_file else yaml.load(text, Loader=_LOADER)
    except (yaml.YAMLError, json.JSONDecodeError) as error:
        first = " ".join(str(error).split())
        raise ConceptMapError(f"{path}: not {'JSON' if json_file else 'YAML'}: {first}") from None


def write_document(path: str | Path, document: Mapping[str, Any]) -> Path:
    """Write a concept-map document as YAML (short lists such as means inline), or as JSON
    when ``path`` ends in ``.json``, atomically (a temporary file renamed over ``path``);
    floats keep every digit, so the file loads back to the same numbers."""
    path = Path(path)
    if path.suffix.lower() == ".json":
        text = json.dumps(plain(document), ensure_ascii=False, indent=1) + "\n"
    else:
        text = _yaml_text(document)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)
    return path


def _yaml_text(document: Mapping[str, Any]) -> str:
    """The document as YAML (short lists such as means inline)."""
    return yaml.dump(
        plain(document),
        Dumper=_DUMPER,
        sort_keys=False,
        allow_unicode=True,
        default_flow_style=None,
        width=100,
    )


def plain(value: Any) -> Any:
    """Mappings as dicts, tuples and arrays as lists, numpy numbers as Python's."""
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [plain(v) for v in value]
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value
