"""The output folder of a run: nothing a user recorded is lost.

- ``config.json``: how the run was made (to resume it);
- ``observations.jsonl``: every observation, appended and flushed to disk as it arrives;
- ``checkpoint.pt``: the explorer and filter state with the metric rows, written atomically
  (a temporary file renamed over the old one) every ``checkpoint_every`` steps;
- ``steps.csv``, ``summary.json``, ``final.png`` and ``tensorboard/`` at the end.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import warnings
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from spcoae_torch.errors import UserError
from spcoae_torch.exploration.run_files import (
    TornLogWarning,
    read_checkpoint,
    read_log,
    rewrite_log,
    write_checkpoint,
)

CONFIG, LOG, CHECKPOINT = "config.json", "observations.jsonl", "checkpoint.pt"
OUTPUTS = (CONFIG, LOG, CHECKPOINT, "steps.csv", "summary.json", "final.png", "tensorboard")


def to_json(value: Any) -> Any:
    """Plain JSON values from numpy/torch values (arrays become lists, paths strings)."""
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, torch.Tensor | np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Mapping):
        return {str(k): to_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_json(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


class RunFolder:
    """One run's output folder."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def holds_a_run(self) -> bool:
        return (self.path / CONFIG).exists() or (self.path / LOG).exists()

    def create(self, config: Mapping[str, Any], *, overwrite: bool = False) -> None:
        """Start a new run here; refuses a folder holding another run unless ``overwrite``."""
        if self.holds_a_run():
            if not overwrite:
                raise UserError(
                    f"{self.path} holds another run: pass --resume {self.path} to continue "
                    "it or --overwrite to replace it"
                )
            for name in OUTPUTS:
                target = self.path / name
                if target.is_dir():
                    shutil.rmtree(target)
                elif target.exists():
                    target.unlink()
        self.path.mkdir(parents=True, exist_ok=True)
        self.write_json(CONFIG, config)

    def config(self) -> dict[str, Any]:
        try:
            return json.loads((self.path / CONFIG).read_text())
        except FileNotFoundError:
            raise UserError(f"{self.path} holds no run to resume (no {CONFIG})") from None
        except json.JSONDecodeError as error:
            raise UserError(f"{self.path / CONFIG} is corrupt: {error}") from None

    # -- the observation log -----------------------------------------------------------------
    def append_observation(self, record: Mapping[str, Any]) -> None:
        """Append one record to the log and force it to disk."""
        with open(self.path / LOG, "a", encoding="utf-8") as handle:
            handle.write(json.dumps(to_json(record), ensure_ascii=False) + "\n")
            handle.flush()
            os.fsync(handle.fileno())

    def observations(self) -> list[dict[str, Any]]:
        """Every complete record of the log, checked (:func:`~.run_files.read_log`): a torn
        last line is left out with a :class:`~.run_files.TornLogWarning`.

        Raises:
            LogError: a damaged line before the last, or a record with a wrong field.
        """
        return read_log(self.path / LOG).records

    def truncate_log(self, keep: int) -> None:
        """Keep the first ``keep`` records: a torn tail is dropped from the file (rewritten
        atomically) before appending again; a clean log of at most ``keep`` records is left
        as it is."""
        path = self.path / LOG
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TornLogWarning)  # observations() has said it
            contents = read_log(path)
        if path.exists() and (not contents.clean or keep < len(contents.lines)):
            rewrite_log(path, contents.lines[:keep])

    # -- checkpoints -------------------------------------------------------------------------
    def save_checkpoint(self, state: Mapping[str, Any]) -> None:
        """Write ``state`` atomically, as plain data only (:func:`~.run_files.plain_state`)."""
        write_checkpoint(self.path / CHECKPOINT, state)

    def load_checkpoint(self) -> dict[str, Any] | None:
        """The checkpoint, loaded with ``weights_only=True``; ``None`` when there is none.

        Raises:
            CheckpointError: a damaged file, not a checkpoint, or one holding objects.
        """
        path = self.path / CHECKPOINT
        if not path.exists():
            return None
        return read_checkpoint(path, self.path / LOG)

    # -- final outputs -----------------------------------------------------------------------
    def write_json(self, name: str, value: Any) -> None:
        tmp = self.path / (name + ".tmp")
        tmp.write_text(
            json.dumps(to_json(value), indent=2, ensure_ascii=False) + "\n", encoding="utf-8"
        )
        os.replace(tmp, self.path / name)

    def write_csv(
        self, name: str, rows: Iterable[Mapping[str, Any]], columns: Sequence[str]
    ) -> None:
        with open(self.path / name, "w", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(columns), extrasaction="ignore")
            writer.writeheader()
            for row in rows:
                writer.writerow({k: to_json(row.get(k)) for k in columns})
