"""The two files of a run folder that a crash or a stranger can damage, read safely.

- The checkpoint holds plain data only (tensors, numbers, strings, None, lists and dicts):
  :func:`plain_state` converts what a ``state_dict`` may hold (tuples, numpy arrays and scalars,
  paths) and refuses anything else, so that :func:`read_checkpoint` can load it with
  ``torch.load(weights_only=True)``, which rebuilds no other object and so runs no code.
- The observation log (JSON lines) is checked record by record (:func:`read_log`): a broken
  *last* line is a write cut short by a crash (reported, then dropped); a broken line before it,
  or a record with a wrong field, means the log is damaged (:class:`LogError`).
"""

from __future__ import annotations

import json
import os
import pickle
import re
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from spcoae_torch.errors import UserError

#: The leaf values a checkpoint may hold (besides lists and dicts of them).
PLAIN_LEAVES = (torch.Tensor, str, int, float, bool, type(None))
#: A record field that is not there (None is a value a field can hold).
_MISSING = object()


class CheckpointError(UserError, ValueError):
    """A checkpoint that cannot be loaded (damaged, not a checkpoint, or holding objects)."""


class LogError(UserError, ValueError):
    """An observation log that is damaged beyond a torn last line, or holds a bad record."""


class TornLogWarning(UserWarning):
    """The last line of an observation log was cut short (a crash mid-write); it is dropped."""


# -- checkpoints --------------------------------------------------------------------------------
def plain_state(value: Any, where: str = "checkpoint") -> Any:
    """``value`` as tensors, numbers, strings, None, lists and dicts only.

    Tuples become lists, numpy arrays lists, numpy scalars Python numbers and paths strings
    (every ``load_state_dict`` here reads lists wherever it wrote tuples or arrays).

    Raises:
        TypeError: a value of another type, named by its place in ``value`` (``where``).
    """
    if isinstance(value, Mapping):
        out = {}
        for key, item in value.items():
            if not isinstance(key, str | int | float | bool | type(None)):
                raise TypeError(f"{where}: key {key!r} is a {type(key).__name__}")
            out[key] = plain_state(item, f"{where}[{key!r}]")
        return out
    if isinstance(value, list | tuple):
        return [plain_state(item, f"{where}[{k}]") for k, item in enumerate(value)]
    if isinstance(value, np.ndarray):
        return plain_state(value.tolist(), where)
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if type(value) is torch.Tensor or isinstance(value, PLAIN_LEAVES[1:]):
        return value
    raise TypeError(
        f"{where} is a {type(value).__name__}: a checkpoint holds only tensors, numbers, "
        "strings, None, lists and dicts"
    )


def write_checkpoint(path: Path, state: Mapping[str, Any]) -> None:
    """Write ``state`` (made plain) to ``path`` atomically: a temporary file renamed over it."""
    tmp = path.with_name(path.name + ".tmp")
    torch.save(plain_state(dict(state)), tmp)
    os.replace(tmp, path)


def read_checkpoint(path: Path, log: Path) -> dict[str, Any]:
    """Load a checkpoint written by :func:`write_checkpoint` (``weights_only=True``).

    Raises:
        CheckpointError: the file is damaged, is not a checkpoint, or holds objects other than
            plain data (refused unbuilt: loading them could run code); the message names the
            file and says that the observations are safe in ``log``.
    """
    keep = (
        f"the observations are safe in {log}: delete {path.name} and resume to replay them "
        "from the start"
    )
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        raise CheckpointError(
            f"{path} was refused: it holds {_refused_object(error)}, not only tensors, numbers "
            f"and strings, and loading it could run code; {keep}"
        ) from None
    except Exception as error:  # noqa: BLE001 - any other failure: damaged or not a checkpoint
        reason = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise CheckpointError(
            f"{path} is corrupt or not a checkpoint ({type(error).__name__}: {reason[:200]}); "
            f"{keep}"
        ) from None
    if not isinstance(state, dict) or not isinstance(state.get("explorer"), dict):
        raise CheckpointError(f"{path} is not a run's checkpoint (no explorer state); {keep}")
    return state


def _refused_object(error: Exception) -> str:
    """The Python object named in a ``weights_only`` refusal, as far as the message says."""
    found = re.search(r"Unsupported global: GLOBAL (\S+)", str(error))
    if found:
        return f"the Python object {found.group(1)}"
    found = re.search(r"WeightsUnpickler error: ([^\n]+)", str(error))
    return f"something else ({found.group(1)[:120]})" if found else "a Python object"


# -- the observation log ------------------------------------------------------------------------
@dataclass(frozen=True)
class LogContents:
    """What :func:`read_log` found.

    Attributes:
        records: the complete records, in order.
        lines: their lines as written (bytes, without the newline).
        torn: the number of the broken last line that was left out, if any.
        clean: whether the file is exactly ``lines``, each ending in a newline.
    """

    records: list[dict[str, Any]]
    lines: list[bytes]
    torn: int | None
    clean: bool


def read_log(path: Path) -> LogContents:
    """The records of an observation log, checked.

    Record ``n`` (line ``n``, from 1) must be an object with ``step`` = ``n``, an int
    ``candidate`` >= 0 and an ``observation`` object (and, optionally, a string
    ``sentence`` or ``answer``: the sentence a teacher said, the text a person typed). A
    last line that is not JSON is a write cut short: it is left out and reported with a
    :class:`TornLogWarning` naming the file and the line.

    Raises:
        LogError: a line before the last that is not JSON, or a record with a wrong field;
            the message names the file, the line and the field.
    """
    if not path.exists():
        return LogContents([], [], None, True)
    data = path.read_bytes()
    lines = data.split(b"\n")
    if lines[-1] == b"":
        lines.pop()  # the newline that ends the last record
    records: list[dict[str, Any]] = []
    for number, line in enumerate(lines, 1):
        try:
            record = json.loads(line.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as error:
            if number < len(lines):
                raise LogError(
                    f"{path}, line {number}, is corrupt ({error}): the log is damaged, not "
                    "cut short by a crash (only the last line can be torn)"
                ) from None
            warnings.warn(
                f"{path}, line {number}, was cut short (a crash while it was written): "
                f"dropped; that step is done again",
                TornLogWarning,
                stacklevel=3,
            )
            lines = lines[: number - 1]
            return LogContents(records, lines, number, False)
        check_record(record, path, number)
        records.append(record)
    return LogContents(records, lines, None, data.endswith(b"\n") or not data)


def check_record(record: Any, path: Path, number: int) -> None:
    """Raise :class:`LogError` naming ``path``, line ``number`` and the field that is wrong."""
    where = f"{path}, line {number}"
    if not isinstance(record, dict):
        raise LogError(f"{where}: a record must be a JSON object, got {_short(record)}")
    step = record.get("step", _MISSING)
    if isinstance(step, bool) or not isinstance(step, int):
        raise LogError(f"{where}: 'step' must be an integer, got {_short(step)}")
    if step != number:
        raise LogError(
            f"{where}: 'step' is {step} out of sequence (line {number} must hold step {number})"
        )
    candidate = record.get("candidate", _MISSING)
    if isinstance(candidate, bool) or not isinstance(candidate, int) or candidate < 0:
        raise LogError(f"{where}: 'candidate' must be an integer >= 0, got {_short(candidate)}")
    observation = record.get("observation", _MISSING)
    if not isinstance(observation, dict):
        raise LogError(
            f"{where}: 'observation' must be an object of modality values, got "
            f"{_short(observation)}"
        )
    for text in ("sentence", "answer"):  # what was said, beside its bag of words
        if text in record and not isinstance(record[text], str | type(None)):
            raise LogError(f"{where}: '{text}' must be a string, got {_short(record[text])}")


def rewrite_log(path: Path, lines: list[bytes]) -> None:
    """Replace the log by ``lines`` (each ended by a newline) atomically and durably."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as handle:
        handle.write(b"".join(line + b"\n" for line in lines))
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)


def _short(value: Any) -> str:
    """A value for a message: its repr, cut to 80 characters, or word of a missing field."""
    text = "nothing (the field is missing)" if value is _MISSING else repr(value)
    return text if len(text) <= 80 else text[:77] + "..."
