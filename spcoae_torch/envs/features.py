"""Image features recorded with the SIGVerse homes: ``googlenet_prob/<i>.csv``.

One file per teaching point: ``num_classes`` (1000) lines, one number each, the GoogLeNet
(ImageNet-1000) class probabilities of the robot's camera image times 100, rounded to integers
(so a file sums to 46-100, not exactly 100: the long tail rounds to 0). Only the first 150
points of each home have one; :func:`~spcoae_torch.envs.sigverse.read_home` gives the others
``None``, and the teacher then leaves the modality out of their observations.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from spcoae_torch.envs.errors import DatasetError

#: Classes of GoogLeNet's ImageNet output, the length of one feature file.
GOOGLENET_CLASSES = 1000


def load_googlenet_features(
    path: str | os.PathLike[str], num_classes: int = GOOGLENET_CLASSES
) -> np.ndarray:
    """Read one ``googlenet_prob/<i>.csv``: ``[num_classes]`` float64, as written (×100).

    Each line holds one finite number >= 0 (integers in the data; decimals are accepted); blank
    lines at the end are ignored.

    Raises:
        DatasetError: naming the file, for a missing or unreadable file, the wrong number of
            lines, a line that is not one number, or a negative or non-finite value.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DatasetError(f"{path}: no such image-feature file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise DatasetError(f"{path}: cannot read the image features ({error})") from None
    lines = text.rstrip().splitlines() if text.strip() else []
    if len(lines) != num_classes:
        raise DatasetError(
            f"{path}: expected {num_classes} lines (one class probability x 100 each), "
            f"found {len(lines)}"
        )
    values = np.empty(num_classes, dtype=np.float64)
    for n, line in enumerate(lines):
        try:
            value = float(line.strip())
        except ValueError:
            raise DatasetError(
                f"{path}, line {n + 1}: expected one number, got {line.strip()!r}"
            ) from None
        if not math.isfinite(value) or value < 0:
            raise DatasetError(
                f"{path}, line {n + 1}: a class probability must be finite and >= 0, got "
                f"{line.strip()!r}"
            )
        values[n] = value
    return values
