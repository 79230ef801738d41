"""Fixtures for the environment tests: small maps written on the fly, and the shared SIGVerse
data (skipped with a reason when absent; ``SPCOAE_REQUIRE_DATA=1`` makes it required)."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from spcoae_torch.paths import sigverse_root

HOMES = ("3LDK_01", "3LDK_02", "3LDK_03", "3LDK_04", "3LDK_05")


def data_required() -> bool:
    """Whether CI asked for the shared data (``SPCOAE_REQUIRE_DATA`` set and not 0)."""
    return os.environ.get("SPCOAE_REQUIRE_DATA", "").strip() not in ("", "0", "false", "no")


@pytest.fixture(scope="session")
def sigverse_dir() -> Path:
    """The SIGVerse 3LDK folder with its five homes; skips (or fails, when required) if it is
    missing."""
    root = sigverse_root()
    missing = [home for home in HOMES if not (root / home / "map").is_dir()]
    if missing:
        reason = (
            f"the SIGVerse 3LDK data is not at {root} (missing {', '.join(missing)}); set "
            "SPCOAE_SIGVERSE to its folder"
        )
        if data_required():
            pytest.fail(f"{reason} -- required because SPCOAE_REQUIRE_DATA is set")
        pytest.skip(reason)
    return root


@pytest.fixture
def write_map(tmp_path: Path) -> Callable[..., Path]:
    """``write_map(pixels, name="m", resolution=0.1, origin=(0, 0, 0), fmt="pgm", **yaml)``
    writes an 8-bit image and its ROS YAML under a temporary folder; returns the YAML."""

    def write(
        pixels: np.ndarray,
        name: str = "m",
        resolution: float = 0.1,
        origin: tuple[float, ...] = (0.0, 0.0, 0.0),
        fmt: str = "pgm",
        **extra: object,
    ) -> Path:
        image = tmp_path / f"{name}.{fmt}"
        Image.fromarray(np.asarray(pixels, dtype=np.uint8)).save(
            image, format="PPM" if fmt == "pgm" else fmt.upper()
        )
        lines = {
            "image": image.name,
            "resolution": resolution,
            "origin": list(origin),
            "negate": 0,
            "occupied_thresh": 0.65,
            "free_thresh": 0.196,
            **extra,
        }
        text = "".join(f"{key}: {value}\n" for key, value in lines.items())
        path = tmp_path / f"{name}.yaml"
        path.write_text(text, encoding="utf-8")
        return path

    return write


@pytest.fixture
def room_pixels() -> Callable[..., np.ndarray]:
    """``room_pixels(height, width, border=1)``: ``[H, W]`` uint8 map pixels, free (254)
    inside a wall (0) ``border`` cells thick."""

    def make(height: int, width: int, border: int = 1) -> np.ndarray:
        pixels = np.full((height, width), 254, dtype=np.uint8)
        pixels[:border, :] = 0
        pixels[-border:, :] = 0
        pixels[:, :border] = 0
        pixels[:, -border:] = 0
        return pixels

    return make
