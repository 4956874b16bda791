"""ROS ``map_server`` occupancy maps in: the YAML and its PGM/PNG image (nav2's format).

The YAML holds ``image`` (relative to the YAML), ``resolution`` (m/cell), ``origin`` [x, y, yaw]
(the pose of the lower-left cell), ``negate``, ``occupied_thresh``, ``free_thresh`` and ``mode``
(``trinary``, ``scale`` or ``raw``).  The cells are classified as nav2's ``map_io`` does: the
shade is the mean of the colour channels (0..1), the occupancy ``1 - shade`` (``shade`` when
``negate``); above ``occupied_thresh`` a cell is occupied, below ``free_thresh`` free, and in
between unknown (``trinary``; ``scale`` likewise, plus a transparent pixel is unknown; ``raw``
takes the pixel as the occupancy in percent, above 100 unknown).

PyYAML (``SafeLoader``: no Python objects, no tags) reads the YAML, bounded to 1 MiB; Pillow reads
the image after its header has been checked against 8 000 x 8 000 cells and 64 MiB.
"""
from __future__ import annotations

import io
import math
import os
from dataclasses import dataclass

import numpy as np

from core.world.maps.files import MapError, read_regular

MAX_YAML_BYTES = 1 << 20
MAX_IMAGE_BYTES = 64 << 20
MAX_SIDE = 8000
MODES = ("trinary", "scale", "raw")

OCCUPIED, FREE, UNKNOWN = 100, 0, -1


@dataclass
class MapInfo:
    """The YAML's fields (checked)."""

    yaml_path: str
    image: str
    resolution: float
    origin: tuple[float, float, float]
    negate: bool = False
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196
    mode: str = "trinary"

    @property
    def image_path(self) -> str:
        if os.path.isabs(self.image):
            return self.image
        return os.path.join(os.path.dirname(os.path.abspath(self.yaml_path)), self.image)


def _number(path: str, line: int, key: str, value, *, low=None, high=None, low_open=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MapError(f"{path}:{line}", f"must be a number (got {type(value).__name__})", key)
    v = float(value)
    if not math.isfinite(v):
        raise MapError(f"{path}:{line}", "must be a finite number", key)
    if low is not None and (v <= low if low_open else v < low):
        raise MapError(f"{path}:{line}", f"must be {'greater than' if low_open else 'at least'} {low:g} (got {v:g})", key)
    if high is not None and v > high:
        raise MapError(f"{path}:{line}", f"must be at most {high:g} (got {v:g})", key)
    return v


def read_yaml(path: str | os.PathLike) -> MapInfo:
    """The checked fields of a map YAML, or :class:`MapError` naming the file, line and field."""
    import yaml

    path = os.fspath(path)
    data = read_regular(path, MAX_YAML_BYTES, "map YAML")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise MapError(path, f"not UTF-8 text (byte {e.start})") from None
    loader = yaml.SafeLoader(text)
    try:
        root = loader.get_single_node()
        if root is None or not isinstance(root, yaml.MappingNode):
            raise MapError(path, "not a map YAML: expected a mapping of image, resolution, origin, ...")
        fields: dict[str, tuple[object, int]] = {}
        for knode, vnode in root.value:
            key = loader.construct_object(knode, deep=True)
            if isinstance(key, str):
                fields[key] = (loader.construct_object(vnode, deep=True), vnode.start_mark.line + 1)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
        where = f"{path}:{mark.line + 1}" if mark is not None else path
        raise MapError(where, f"malformed YAML: {getattr(e, 'problem', None) or e}") from None
    except RecursionError:
        raise MapError(path, "malformed YAML: nested too deeply") from None
    finally:
        loader.dispose()

    def need(key: str):
        if key not in fields:
            raise MapError(path, "missing (a map YAML needs image, resolution and origin)", key)
        return fields[key]

    image, line = need("image")
    if not isinstance(image, str) or not image.strip():
        raise MapError(f"{path}:{line}", "must be the image's file name", "image")
    res, line = need("resolution")
    resolution = _number(path, line, "resolution", res, low=0.0, low_open=True)
    org, line = need("origin")
    if not isinstance(org, (list, tuple)) or len(org) not in (2, 3):
        raise MapError(f"{path}:{line}", "must be [x, y, yaw]", "origin")
    origin = tuple(_number(path, line, "origin", v) for v in org) + ((0.0,) if len(org) == 2 else ())
    info = MapInfo(path, image.strip(), resolution, origin)  # type: ignore[arg-type]
    if "negate" in fields:
        v, line = fields["negate"]
        if v not in (0, 1) or not isinstance(v, (int, bool)):
            raise MapError(f"{path}:{line}", f"must be 0 or 1 (got {v!r})"[:120], "negate")
        info.negate = bool(v)
    for key in ("occupied_thresh", "free_thresh"):
        if key in fields:
            v, line = fields[key]
            setattr(info, key, _number(path, line, key, v, low=0.0, high=1.0))
    if info.free_thresh > info.occupied_thresh:
        line = fields.get("free_thresh", (None, 0))[1]
        raise MapError(f"{path}:{line}" if line else path, "must not be above occupied_thresh", "free_thresh")
    if "mode" in fields:
        v, line = fields["mode"]
        if v not in MODES:
            raise MapError(f"{path}:{line}", f"must be trinary, scale or raw (got {str(v)[:40]!r})", "mode")
        info.mode = v
    return info


def read_image(info: MapInfo) -> tuple[np.ndarray, np.ndarray | None]:
    """The image as shades 0..1 (rows top to bottom) and its alpha 0..1 (None without one)."""
    from PIL import Image, UnidentifiedImageError

    path = info.image_path
    data = read_regular(path, MAX_IMAGE_BYTES, "map image")
    try:
        with Image.open(io.BytesIO(data)) as im:  # reads the header only
            w, h = im.size
            if w > MAX_SIDE or h > MAX_SIDE:
                raise MapError(path, f"the image is {w} x {h} cells, over the limit of {MAX_SIDE} x {MAX_SIDE}", "image")
            if w < 1 or h < 1:
                raise MapError(path, "the image has no cells", "image")
            im.load()
            mode = im.mode
            if mode == "P":
                im = im.convert("RGBA")
            elif mode == "1":
                im = im.convert("L")
            elif mode in ("CMYK", "YCbCr", "LAB", "HSV"):
                im = im.convert("RGB")
            arr = np.asarray(im)
    except MapError:
        raise
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError, Image.DecompressionBombError) as e:
        raise MapError(path, f"cannot read the image: {e}", "image") from None
    if arr.dtype == np.uint8:
        scale = 255.0
    elif arr.dtype in (np.uint16, np.int32, np.int16, np.uint32):
        scale = 65535.0 if arr.max(initial=0) > 255 else 255.0
    elif arr.dtype.kind == "f":
        scale = 1.0 if float(np.nanmax(arr, initial=0.0)) <= 1.0 else 255.0
    else:
        raise MapError(path, f"unsupported pixel type {arr.dtype}", "image")
    alpha = None
    if arr.ndim == 3:
        channels = arr.shape[2]
        if channels in (2, 4):
            alpha = arr[:, :, -1].astype(np.float32) / scale
            arr = arr[:, :, :-1]
        shade = arr.astype(np.float32).mean(axis=2) / scale
    else:
        shade = arr.astype(np.float32) / scale
    return np.nan_to_num(shade, nan=0.0), alpha


def classify(info: MapInfo, shade: np.ndarray, alpha: np.ndarray | None, *,
             occupied_thresh: float | None = None, free_thresh: float | None = None) -> np.ndarray:
    """Cells as OCCUPIED (100), FREE (0) or UNKNOWN (-1), int8, rows top to bottom."""
    occ_t = info.occupied_thresh if occupied_thresh is None else occupied_thresh
    free_t = info.free_thresh if free_thresh is None else free_thresh
    out = np.full(shade.shape, UNKNOWN, dtype=np.int8)
    if info.mode == "raw":
        value = np.rint(shade * 255.0)
        known = value <= 100
        out[known & (value >= occ_t * 100.0)] = OCCUPIED
        out[known & (value <= free_t * 100.0)] = FREE
        return out
    occ = shade if info.negate else 1.0 - shade
    out[occ > occ_t] = OCCUPIED
    out[occ < free_t] = FREE
    if info.mode == "scale" and alpha is not None:
        out[alpha < 1.0] = UNKNOWN
    return out


@dataclass
class RosMap:
    info: MapInfo
    cells: np.ndarray  # int8 OCCUPIED/FREE/UNKNOWN, rows top to bottom

    @property
    def width(self) -> int:
        return int(self.cells.shape[1])

    @property
    def height(self) -> int:
        return int(self.cells.shape[0])

    def blocked(self, unknown: str = "block") -> np.ndarray:
        """Blocked cells, rows bottom to top (row 0 at the origin): occupied, and unknown ones
        unless ``unknown == "free"``."""
        b = self.cells == OCCUPIED
        if unknown != "free":
            b |= self.cells == UNKNOWN
        return b[::-1]


def load(path: str | os.PathLike, *, occupied_thresh: float | None = None, free_thresh: float | None = None) -> RosMap:
    info = read_yaml(path)
    shade, alpha = read_image(info)
    return RosMap(info, classify(info, shade, alpha, occupied_thresh=occupied_thresh, free_thresh=free_thresh))
