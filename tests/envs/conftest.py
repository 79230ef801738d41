"""Fixtures for the environment tests: small maps written on the fly (the shared SIGVerse data's
``sigverse_dir`` is in the tests' root ``conftest.py``)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from PIL import Image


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
