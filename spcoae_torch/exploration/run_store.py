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
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from spcoae_torch.errors import UserError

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
        """Every complete record of the log (a torn last line is ignored)."""
        path = self.path / LOG
        if not path.exists():
            return []
        records = []
        lines = path.read_text(encoding="utf-8").splitlines()
        for number, line in enumerate(lines, 1):
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                if number == len(lines):
                    break  # a write cut short by a crash: that step is redone
                raise UserError(f"{path}, line {number}, is corrupt") from None
        return records

    def truncate_log(self, keep: int) -> None:
        """Keep the first ``keep`` records (drop a torn tail before appending again)."""
        records = self.observations()[:keep]
        tmp = self.path / (LOG + ".tmp")
        tmp.write_text(
            "".join(json.dumps(r, ensure_ascii=False) + "\n" for r in records), encoding="utf-8"
        )
        os.replace(tmp, self.path / LOG)

    # -- checkpoints -------------------------------------------------------------------------
    def save_checkpoint(self, state: Mapping[str, Any]) -> None:
        tmp = self.path / (CHECKPOINT + ".tmp")
        torch.save(dict(state), tmp)
        os.replace(tmp, self.path / CHECKPOINT)

    def load_checkpoint(self) -> dict[str, Any] | None:
        path = self.path / CHECKPOINT
        if not path.exists():
            return None
        try:
            return torch.load(path, weights_only=False)
        except Exception as error:  # noqa: BLE001 - any unpickling failure means corrupt
            raise UserError(
                f"{path} is corrupt and cannot be loaded ({error}); the "
                f"observations are safe in {self.path / LOG}"
            ) from None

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
