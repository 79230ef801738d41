"""Occupancy grid maps in the ROS ``map_server`` format (a YAML file and an image).

The grid is ``[H, W]`` int8 with the values of ROS ``nav_msgs/OccupancyGrid``: :data:`FREE` (0),
:data:`OCCUPIED` (100) and :data:`UNKNOWN` (-1). Row 0 of the grid is row 0 of the image, the top
of the picture, which is the *largest* y; column 0 is the smallest x. A cell ``(row, col)`` covers
the square whose lower-left corner is ``origin + ((col), (H - 1 - row)) * resolution`` in the map
frame, rotated by the origin's yaw.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from PIL import Image, UnidentifiedImageError

from spcoae_torch.envs.errors import MapError

#: Grid value of a free cell (ROS convention).
FREE: int = 0
#: Grid value of an occupied cell (ROS convention).
OCCUPIED: int = 100
#: Grid value of a cell of unknown occupancy (ROS convention).
UNKNOWN: int = -1

#: The pixel values ``map_saver`` writes for free, occupied and unknown cells.
_PIXEL = {FREE: 254, OCCUPIED: 0, UNKNOWN: 205}
_MODES = ("trinary", "scale", "raw")


@dataclass(eq=False)
class OccupancyMap:
    """A 2-D occupancy grid with its placement in the world.

    Attributes:
        grid: ``[H, W]`` int8, each cell :data:`FREE`, :data:`OCCUPIED` or :data:`UNKNOWN`;
            read-only (derived data such as the travel graph is cached per map).
        resolution: metres per cell (> 0).
        origin: ``[3]`` float64, ``(x, y, yaw)`` of the lower-left corner of the lower-left cell.
        source: the YAML file it was loaded from, if any.
    """

    grid: np.ndarray
    resolution: float
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    source: Path | None = None

    def __post_init__(self) -> None:
        grid = np.array(self.grid, dtype=np.int8)
        if grid.ndim != 2 or grid.size == 0:
            raise MapError(f"an occupancy grid must be a non-empty 2-D array, got {grid.shape}")
        bad = ~np.isin(grid, (FREE, OCCUPIED, UNKNOWN))
        if bad.any():
            raise MapError(
                f"grid values must be FREE (0), OCCUPIED (100) or UNKNOWN (-1); "
                f"found {sorted(set(grid[bad].tolist()))[:5]}"
            )
        grid.flags.writeable = False
        self.grid = grid
        self.resolution = _positive(self.resolution, "resolution", self.source)
        origin = np.asarray(self.origin, dtype=np.float64).reshape(-1)
        if origin.size == 2:
            origin = np.append(origin, 0.0)
        if origin.size != 3 or not np.isfinite(origin).all():
            raise MapError(f"origin must be [x, y] or [x, y, yaw] of finite numbers, got {origin}")
        self.origin = origin

    # ------------------------------------------------------------------ geometry
    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)``: rows and columns."""
        return self.grid.shape  # type: ignore[return-value]

    @property
    def free(self) -> np.ndarray:
        """``[H, W]`` bool: the free cells."""
        return self.grid == FREE

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the grid in the map frame before its yaw."""
        h, w = self.shape
        x0, y0 = float(self.origin[0]), float(self.origin[1])
        return (x0, x0 + w * self.resolution, y0, y0 + h * self.resolution)

    def world_to_cell(self, xy: Any) -> tuple[np.ndarray, np.ndarray]:
        """The cell holding each world point.

        Args:
            xy: ``[..., 2]`` world coordinates in metres.

        Returns:
            ``(rows, cols)``, each int64 ``[...]``; they may lie outside the grid
            (see :meth:`in_bounds`).
        """
        xy = np.asarray(xy, dtype=np.float64)
        if xy.shape[-1:] != (2,):
            raise ValueError(f"world points must have shape [..., 2], got {xy.shape}")
        local = self.to_map_frame(xy) / self.resolution
        cols = np.floor(local[..., 0] + 1e-9).astype(np.int64)
        rows = self.shape[0] - 1 - np.floor(local[..., 1] + 1e-9).astype(np.int64)
        return rows, cols

    def cell_to_world(self, rows: Any, cols: Any) -> np.ndarray:
        """The world coordinates of cell centres.

        Args:
            rows, cols: integer arrays of the same shape ``[...]``.

        Returns:
            ``[..., 2]`` float64 world coordinates in metres.
        """
        rows = np.asarray(rows)
        cols = np.asarray(cols)
        local = np.stack(
            [(cols + 0.5) * self.resolution, (self.shape[0] - 1 - rows + 0.5) * self.resolution],
            axis=-1,
        ).astype(np.float64)
        return self.from_map_frame(local)

    def in_bounds(self, rows: Any, cols: Any) -> np.ndarray:
        """``[...]`` bool: whether each ``(row, col)`` lies on the grid."""
        rows = np.asarray(rows)
        cols = np.asarray(cols)
        h, w = self.shape
        return (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)

    def is_free(self, xy: Any) -> np.ndarray:
        """``[...]`` bool: whether each world point ``[..., 2]`` lies on a free cell."""
        rows, cols = self.world_to_cell(xy)
        inside = self.in_bounds(rows, cols)
        out = np.zeros(rows.shape, dtype=bool)
        out[inside] = self.grid[rows[inside], cols[inside]] == FREE
        return out

    def to_map_frame(self, xy: np.ndarray) -> np.ndarray:
        """``[..., 2]`` world points in the map frame: relative to the origin, unrotated."""
        xy = np.asarray(xy, dtype=np.float64)
        d = xy - self.origin[:2]
        yaw = self.origin[2]
        if yaw == 0.0:
            return d
        c, s = math.cos(yaw), math.sin(yaw)
        return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)

    def from_map_frame(self, local: np.ndarray) -> np.ndarray:
        """``[..., 2]`` map-frame points (see :meth:`to_map_frame`) in the world."""
        local = np.asarray(local, dtype=np.float64)
        yaw = self.origin[2]
        if yaw != 0.0:
            c, s = math.cos(yaw), math.sin(yaw)
            local = np.stack(
                [c * local[..., 0] - s * local[..., 1], s * local[..., 0] + c * local[..., 1]],
                axis=-1,
            )
        return local + self.origin[:2]

    # ------------------------------------------------------------------ files
    @classmethod
    def load(cls, yaml_path: str | Path) -> OccupancyMap:
        """Read a ROS ``map_server`` map: its YAML and the image it names.

        The YAML keys are ``image`` (relative to the YAML's folder), ``resolution``, ``origin``,
        ``negate``, ``occupied_thresh``, ``free_thresh`` and ``mode`` (``trinary``, ``scale`` or
        ``raw``); optional ``width``/``height`` are checked against the image. Images are read by
        Pillow: PGM (P5 binary and P2 ASCII, 8 or 16 bit), PNG and the rest. A pixel's occupancy
        ``p`` (``(255 - v) / 255``, or ``v / 255`` when negated; ``v / 100`` in raw mode) gives
        OCCUPIED when ``p > occupied_thresh``, FREE when ``p < free_thresh`` and UNKNOWN
        otherwise, as ``map_server`` does in trinary mode.

        Raises:
            MapError: a missing or malformed YAML or image, or inconsistent values; the message
                names the file and the problem.
        """
        path = Path(yaml_path)
        meta = _read_yaml(path)
        image_path = _image_path(meta, path)
        resolution = _positive(meta.get("resolution"), "resolution", path)
        origin = _origin(meta.get("origin"), path)
        negate = _flag(meta.get("negate", 0), "negate", path)
        occ_th = _fraction(meta.get("occupied_thresh", 0.65), "occupied_thresh", path)
        free_th = _fraction(meta.get("free_thresh", 0.196), "free_thresh", path)
        if free_th >= occ_th:
            raise MapError(
                f"{path}: free_thresh ({free_th}) must be below occupied_thresh ({occ_th})"
            )
        mode = str(meta.get("mode", "trinary")).strip().lower()
        if mode not in _MODES:
            raise MapError(f"{path}: mode must be one of {', '.join(_MODES)}, got {mode!r}")
        values, has_alpha = _read_image(image_path, path)
        _check_size(meta, values.shape[:2], image_path, path)
        grid = _classify(values, has_alpha, mode, negate, occ_th, free_th)
        return cls(grid=grid, resolution=resolution, origin=origin, source=path)

    def save(self, yaml_path: str | Path, image: str | Path | None = None) -> Path:
        """Write the map as ``map_saver`` does: a trinary image (254 free, 0 occupied, 205
        unknown) and a YAML beside it. The image is PGM P5 unless ``image`` ends in ``.png``.

        Args:
            yaml_path: the YAML file to write.
            image: the image file name, relative to the YAML's folder (default: the YAML's
                stem with ``.pgm``).

        Returns:
            The image's path.
        """
        yaml_path = Path(yaml_path)
        image_rel = Path(image) if image is not None else Path(yaml_path.stem + ".pgm")
        image_path = image_rel if image_rel.is_absolute() else yaml_path.parent / image_rel
        pixels = np.full(self.shape, _PIXEL[UNKNOWN], dtype=np.uint8)
        pixels[self.grid == FREE] = _PIXEL[FREE]
        pixels[self.grid == OCCUPIED] = _PIXEL[OCCUPIED]
        fmt = "PNG" if image_path.suffix.lower() == ".png" else "PPM"
        image_path.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(pixels, mode="L").save(image_path, format=fmt)
        x, y, yaw = (float(v) for v in self.origin)
        yaml_path.write_text(
            f"image: {image_rel.as_posix()}\n"
            f"mode: trinary\n"
            f"resolution: {self.resolution:.6f}\n"
            f"origin: [{x:.6f}, {y:.6f}, {yaw:.6f}]\n"
            f"negate: 0\n"
            f"occupied_thresh: 0.65\n"
            f"free_thresh: 0.196\n",
            encoding="utf-8",
        )
        return image_path


# ---------------------------------------------------------------------- parsing helpers
def _read_yaml(path: Path) -> Mapping[str, Any]:
    if not path.is_file():
        raise MapError(f"{path}: map YAML not found")
    try:
        meta = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as error:
        raise MapError(f"{path}: not a valid YAML file ({one_line(error)})") from None
    if not isinstance(meta, dict):
        raise MapError(f"{path}: a map YAML must be a mapping with image, resolution, origin")
    missing = [key for key in ("image", "resolution", "origin") if key not in meta]
    if missing:
        raise MapError(f"{path}: missing required key(s): {', '.join(missing)}")
    return meta


def _image_path(meta: Mapping[str, Any], yaml_path: Path) -> Path:
    image = meta["image"]
    if not isinstance(image, str) or not image.strip():
        raise MapError(f"{yaml_path}: 'image' must be a file name, got {image!r}")
    path = Path(image.strip())
    if not path.is_absolute():
        path = yaml_path.parent / path
    if path.is_dir():
        raise MapError(f"{yaml_path}: the map image {path} is a folder, not an image")
    if not path.is_file():
        raise MapError(f"{yaml_path}: the map image {path} does not exist")
    return path


def _number(value: Any, name: str, where: Path | None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        prefix = f"{where}: " if where else ""
        raise MapError(f"{prefix}{name} must be a finite number, got {value!r}")
    return float(value)


def _positive(value: Any, name: str, where: Path | None) -> float:
    number = _number(value, name, where)
    if number <= 0:
        prefix = f"{where}: " if where else ""
        raise MapError(f"{prefix}{name} must be > 0, got {value!r}")
    return number


def _fraction(value: Any, name: str, where: Path) -> float:
    number = _number(value, name, where)
    if not 0.0 <= number <= 1.0:
        raise MapError(f"{where}: {name} must lie in [0, 1], got {value!r}")
    return number


def _flag(value: Any, name: str, where: Path) -> bool:
    if value in (0, 1) or isinstance(value, bool):
        return bool(value)
    raise MapError(f"{where}: {name} must be 0 or 1, got {value!r}")


def _origin(value: Any, where: Path) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) not in (2, 3):
        raise MapError(f"{where}: origin must be [x, y, yaw], got {value!r}")
    return np.array([_number(v, "origin", where) for v in value], dtype=np.float64)


def _check_size(meta: Mapping[str, Any], hw: tuple[int, int], image: Path, where: Path) -> None:
    for key, actual in (("height", hw[0]), ("width", hw[1])):
        if key in meta and meta[key] != actual:
            raise MapError(
                f"{where}: the image {image} is {hw[1]} x {hw[0]} pixels but the YAML says "
                f"{key}: {meta[key]!r}"
            )


def one_line(error: BaseException) -> str:
    """An error's message on one line (YAML errors span several, with a caret drawing)."""
    return " ".join(str(error).split())


#: The largest ratio of decompressed to compressed size that deflate (PNG) can reach.
_DEFLATE_RATIO = 1032
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}


def image_size_problem(path: Path) -> str | None:
    """What is wrong with the size an image's header declares, read before any pixel is
    decoded (so a header claiming 10^9 x 10^9 pixels allocates nothing), or ``None``.

    For PGM/PBM/PPM (binary and ASCII) and PNG the header's width and height must be > 0 and
    the file must be long enough to hold that many pixels (for PNG: at the best compression
    deflate can reach); other formats are left to Pillow.
    """
    with open(path, "rb") as handle:
        head = handle.read(1024)
    declared = _pnm_size(head) or _png_size(head)
    if declared is None:
        return None
    width, height, least = declared
    if width == 0 or height == 0:
        return f"its header says {width} x {height} pixels: the image is empty"
    size = path.stat().st_size
    if least > size:
        return (
            f"its header says {width} x {height} pixels, which need at least {least} bytes, "
            f"but the file has {size}: it is truncated or its header is wrong"
        )
    return None


def _pnm_size(head: bytes) -> tuple[int, int, int] | None:
    """``(width, height, least file bytes)`` from a Netpbm header (P1-P6), else ``None``."""
    if len(head) < 2 or head[:1] != b"P" or head[1:2] not in (b"1", b"2", b"3", b"4", b"5", b"6"):
        return None
    kind = int(head[1:2])
    tokens, pos = [], 2
    while len(tokens) < (2 if kind in (1, 4) else 3):
        while pos < len(head) and (head[pos : pos + 1].isspace() or head[pos : pos + 1] == b"#"):
            if head[pos : pos + 1] == b"#":
                end = head.find(b"\n", pos)
                pos = len(head) if end < 0 else end
            pos += 1
        start = pos
        while pos < len(head) and head[pos : pos + 1].isdigit():
            pos += 1
        if pos == start:
            return None  # not a number where the header needs one: Pillow says what
        tokens.append(int(head[start:pos]))
    width, height = tokens[0], tokens[1]
    offset = pos + 1  # one whitespace character ends the header
    sample = 2 if kind not in (1, 4) and tokens[2] > 255 else 1
    channels = 3 if kind in (3, 6) else 1
    values = width * height * channels
    if kind == 4:
        least = offset + height * -(-width // 8)
    elif kind in (5, 6):
        least = offset + values * sample
    elif kind == 1:
        least = offset + values  # one character per pixel, separators optional
    else:
        least = offset + max(0, 2 * values - 1)  # one digit per value and a separator
    return width, height, least


def _png_size(head: bytes) -> tuple[int, int, int] | None:
    """``(width, height, least file bytes)`` from a PNG's IHDR chunk, else ``None``."""
    if len(head) < 26 or head[:8] != _PNG_SIGNATURE or head[12:16] != b"IHDR":
        return None
    width, height = int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    bits = head[24] * _PNG_CHANNELS.get(head[25], 1)
    raw = height * (1 + -(-width * bits // 8))  # each row: a filter byte and its samples
    return width, height, raw // _DEFLATE_RATIO


def _read_image(path: Path, where: Path) -> tuple[np.ndarray, bool]:
    """``[H, W, C]`` float64 pixel values on the 0..255 scale, and whether channel C-1 is
    alpha."""
    problem = image_size_problem(path)
    if problem is not None:
        raise MapError(f"{where}: the map image {path} is damaged: {problem}")
    try:
        with Image.open(path) as image:
            image.load()
            mode = image.mode
            if mode in ("I", "I;16", "I;16B", "I;16L"):
                pixels = np.asarray(image, dtype=np.float64)
                pixels = pixels * (255.0 / 65535.0)  # Pillow scales 16-bit maxval to 65535
                return pixels[..., None], False
            if mode not in ("L", "LA", "RGB", "RGBA", "1", "P", "F"):
                image = image.convert("RGBA" if "A" in mode else "RGB")
            elif mode in ("1", "P"):
                image = image.convert("RGBA" if "transparency" in image.info else "L")
            pixels = np.asarray(image, dtype=np.float64)
            has_alpha = image.mode in ("LA", "RGBA")
    except (OSError, UnidentifiedImageError, ValueError, SyntaxError) as error:
        raise MapError(f"{where}: cannot read the map image {path} ({one_line(error)})") from None
    except Image.DecompressionBombError as error:
        raise MapError(f"{where}: the map image {path} is too large ({error})") from None
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    if pixels.shape[0] == 0 or pixels.shape[1] == 0:
        raise MapError(f"{where}: the map image {path} is empty")
    return pixels, has_alpha


def _classify(
    pixels: np.ndarray, has_alpha: bool, mode: str, negate: bool, occ_th: float, free_th: float
) -> np.ndarray:
    """``[H, W]`` int8 grid from ``[H, W, C]`` pixels, as ``map_server`` classes them."""
    color = pixels[..., :-1] if has_alpha and pixels.shape[-1] > 1 else pixels
    value = color.mean(axis=-1)
    if mode == "raw":
        occupancy = np.where(value <= 100, value / 100.0, np.nan)
    else:
        occupancy = value / 255.0 if negate else (255.0 - value) / 255.0
    grid = np.full(value.shape, UNKNOWN, dtype=np.int8)
    with np.errstate(invalid="ignore"):
        grid[occupancy > occ_th] = OCCUPIED
        grid[occupancy < free_th] = FREE
    return grid
