"""Occupancy grids: ROS map_server maps, ASCII maps, the paper's random maps.

Conventions
-----------
* A grid is three boolean layers ``free``, ``occupied``, ``unknown`` of shape
  ``(rows, cols)``; exactly one is true in every cell.
* Row 0 is the **bottom** row of the map (smallest y) and column 0 the left column
  (smallest x), so ``row`` grows with y (north) and ``col`` with x (east).  This is the
  ROS world frame: ``origin`` is the world position [m] of the lower-left corner of cell
  (0, 0).  Image files store the top row first; the loaders flip.
* Cell (r, c) covers ``[ox + c*s, ox + (c+1)*s) x [oy + r*s, oy + (r+1)*s)`` for cell
  size ``s`` [m]; its centre is half a cell further.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import yaml
from scipy import ndimage

from gasbench.errors import GasbenchError, did_you_mean, file_not_found, read_bytes, read_yaml, require_finite

__all__ = [
    "OccupancyGrid",
    "from_ascii",
    "load_ros_map",
    "random_map",
    "read_pgm",
    "resample",
    "save_ros_map",
    "three_by_three_maps",
]

#: Values written by :func:`save_ros_map` (map_server trinary convention).
PGM_FREE, PGM_UNKNOWN, PGM_OCCUPIED = 254, 205, 0


@dataclasses.dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """Free / occupied / unknown layers of a 2-D map.

    Attributes:
        occupied: ``(rows, cols)`` bool, cells holding an obstacle.
        unknown: ``(rows, cols)`` bool, cells never observed; the rest are free.
        cell_size: edge length of a cell [m].
        origin: world position (x, y) [m] of the lower-left corner of cell (0, 0).
        source: where the grid came from (a path or a generator description).
    """

    occupied: np.ndarray
    unknown: np.ndarray
    cell_size: float
    origin: tuple[float, float] = (0.0, 0.0)
    source: str = ""

    def __post_init__(self) -> None:
        occ = np.ascontiguousarray(self.occupied, dtype=bool)
        unk = np.ascontiguousarray(self.unknown, dtype=bool) & ~occ
        if occ.ndim != 2 or occ.shape != unk.shape:
            raise GasbenchError(
                f"occupancy layers must be 2-D and of one shape, got {occ.shape} and {unk.shape}"
            )
        if not (self.cell_size > 0 and math.isfinite(self.cell_size)):
            raise GasbenchError(f"cell size must be a positive number of metres, got {self.cell_size}")
        occ.setflags(write=False)
        unk.setflags(write=False)
        object.__setattr__(self, "occupied", occ)
        object.__setattr__(self, "unknown", unk)
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))
        object.__setattr__(self, "cell_size", float(self.cell_size))

    # -- layers and counts ---------------------------------------------------------
    @property
    def free(self) -> np.ndarray:
        """``(rows, cols)`` bool: neither occupied nor unknown."""
        return ~(self.occupied | self.unknown)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols)."""
        return self.occupied.shape  # type: ignore[return-value]

    @property
    def n_free(self) -> int:
        return int(self.free.sum())

    @property
    def n_occupied(self) -> int:
        return int(self.occupied.sum())

    @property
    def n_unknown(self) -> int:
        return int(self.unknown.sum())

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) [m] of the map, e.g. for ``imshow(extent=...)``."""
        rows, cols = self.shape
        ox, oy = self.origin
        return (ox, ox + cols * self.cell_size, oy, oy + rows * self.cell_size)

    def span_text(self) -> str:
        """The map's extent in words [m], for messages about points off it."""
        x0, x1, y0, y1 = self.extent
        return f"x {x0:g}..{x1:g} m and y {y0:g}..{y1:g} m"

    def free_cells(self) -> np.ndarray:
        """``(n_free, 2)`` int array of (row, col), in row-major order.

        This order defines the *free-cell index* used by the visibility matrix.
        """
        return np.argwhere(self.free)

    # -- coordinates ------------------------------------------------------------
    def cell_to_world(self, rows: np.ndarray | int, cols: np.ndarray | int) -> tuple[np.ndarray, np.ndarray]:
        """Centre (x, y) [m] of cells (row, col)."""
        s = self.cell_size
        x = self.origin[0] + (np.asarray(cols, dtype=float) + 0.5) * s
        y = self.origin[1] + (np.asarray(rows, dtype=float) + 0.5) * s
        return x, y

    def world_to_cell(self, x: np.ndarray | float, y: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) of the cells containing world points (x, y) [m]; may lie outside."""
        s = self.cell_size
        col = np.floor((np.asarray(x, dtype=float) - self.origin[0]) / s).astype(int)
        row = np.floor((np.asarray(y, dtype=float) - self.origin[1]) / s).astype(int)
        return row, col

    def contains(self, rows: np.ndarray | int, cols: np.ndarray | int) -> np.ndarray:
        """Whether (row, col) lies on the grid."""
        r, c = np.asarray(rows), np.asarray(cols)
        return (r >= 0) & (r < self.shape[0]) & (c >= 0) & (c < self.shape[1])

    def free_components(self) -> tuple[np.ndarray, int]:
        """4-connected components of the free cells: (label array, count); 0 = not free."""
        labels, n = ndimage.label(self.free)
        return labels, int(n)

    def with_layers(self, occupied: np.ndarray | None = None, unknown: np.ndarray | None = None) -> OccupancyGrid:
        """A copy with some layers replaced."""
        return dataclasses.replace(
            self,
            occupied=self.occupied if occupied is None else occupied,
            unknown=self.unknown if unknown is None else unknown,
        )

    def to_ascii(self) -> str:
        """Inverse of :func:`from_ascii` (top row first)."""
        chars = np.full(self.shape, ".", dtype="<U1")
        chars[self.unknown] = "?"
        chars[self.occupied] = "#"
        return "\n".join("".join(row) for row in chars[::-1])

    def fingerprint(self) -> str:
        """Short content hash of the layers, cell size and origin (for plan provenance)."""
        import hashlib

        h = hashlib.sha256()
        h.update(np.asarray(self.shape, dtype=np.int64).tobytes())
        h.update(np.packbits(self.occupied).tobytes())
        h.update(np.packbits(self.unknown).tobytes())
        h.update(repr((self.cell_size, self.origin)).encode())
        return h.hexdigest()[:16]


# -- ROS map_server ----------------------------------------------------------------

def read_pgm(path: str | Path) -> tuple[np.ndarray, int]:
    """Read a binary (P5) or ASCII (P2) PGM, 8- or 16-bit.

    Returns:
        (image, maxval): ``image`` is ``(height, width)`` uint16, top row first.
    """
    path = Path(path)
    data = read_bytes(path, "PGM image")
    magic = data[:2]
    if magic not in (b"P5", b"P2"):
        raise GasbenchError(f"{path}: not a PGM image (magic {magic!r}, expected P5 or P2)")
    # Header: magic, width, height, maxval separated by whitespace, '#' comments allowed.
    fields: list[int] = []
    pos = 2
    while len(fields) < 3:
        while pos < len(data) and data[pos : pos + 1].isspace():
            pos += 1
        if pos >= len(data):
            raise GasbenchError(f"{path}: truncated PGM header")
        if data[pos : pos + 1] == b"#":
            pos = data.find(b"\n", pos)
            if pos < 0:
                raise GasbenchError(f"{path}: truncated PGM header")
            continue
        end = pos
        while end < len(data) and not data[end : end + 1].isspace():
            end += 1
        try:
            fields.append(int(data[pos:end]))
        except ValueError:
            raise GasbenchError(f"{path}: bad PGM header field {data[pos:end]!r}") from None
        pos = end
    width, height, maxval = fields
    if width <= 0 or height <= 0 or not 0 < maxval < 65536:
        raise GasbenchError(f"{path}: bad PGM size {width}x{height} or maxval {maxval} (allowed 1..65535)")
    if magic == b"P5":
        pos += 1  # exactly one whitespace byte after maxval
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype("u1")
        n = width * height
        have = max(len(data) - pos, 0) // dtype.itemsize  # whole pixels; trailing bytes are ignored
        if have < n:
            raise GasbenchError(f"{path}: PGM has {have} pixels, header says {width}x{height}")
        img = np.frombuffer(data, dtype=dtype, count=n, offset=pos).astype(np.uint16)
        if int(img.max(initial=0)) > maxval:
            raise GasbenchError(f"{path}: a pixel is {int(img.max())}, above the header's maxval {maxval}")
    else:
        try:
            values = np.array(data[pos:].split(), dtype=np.int64)
        except ValueError:
            raise GasbenchError(f"{path}: ASCII PGM holds a non-integer pixel") from None
        if values.size < width * height:
            raise GasbenchError(f"{path}: PGM has {values.size} pixels, header says {width}x{height}")
        values = values[: width * height]
        bad = values[(values < 0) | (values > maxval)]
        if bad.size:
            raise GasbenchError(f"{path}: a pixel is {int(bad[0])}; pixels must be 0..maxval ({maxval})")
        img = values.astype(np.uint16)
    return img.reshape(height, width), maxval


def _read_image(path: Path, with_alpha: bool = False) -> tuple[np.ndarray, float, np.ndarray | None]:
    """Image as (pixel values (h, w), full scale, alpha in [0, 1] or None), top row first.

    Colour channels are averaged, as map_server does; with ``with_alpha`` the alpha
    channel is averaged in too (map_server's trinary mode, ROS 1 and nav2 alike).
    Palette images are read as their colours (as nav2's GraphicsMagick decodes them).
    """
    if not path.exists():
        raise file_not_found(path, "map image")
    if path.suffix.lower() in (".pgm", ".pnm"):
        img, maxval = read_pgm(path)
        return img.astype(float), float(maxval), None
    try:
        from PIL import Image

        with Image.open(path) as im:
            im.load()
            if im.mode in ("P", "PA"):  # palette indices are not grey levels
                im = im.convert("RGBA" if im.mode == "PA" or "transparency" in im.info else "RGB")
            mode = im.mode
            arr = np.asarray(im)
    except Exception as exc:
        raise GasbenchError(f"{path}: image does not decode ({exc})") from None
    if arr.dtype == np.uint16 or mode.startswith("I;16"):
        scale = 65535.0
    elif arr.dtype == bool:
        scale = 1.0
    else:
        scale = 255.0
    arr = arr.astype(float)
    alpha = None
    if arr.ndim == 3:
        if arr.shape[2] == 2 and with_alpha:  # grey + alpha: map_server sees R = G = B = grey
            arr = arr[..., [0, 0, 0, 1]]
        if arr.shape[2] in (2, 4):
            alpha = arr[..., -1] / scale
            if not with_alpha:
                arr = arr[..., :-1]
        arr = arr.mean(axis=2)  # map_server averages the channels
    return arr, scale, alpha


def _check_extra_keys(yaml_path: Path, meta: dict, allowed: set[str]) -> None:
    """Keys map_server does not read are ignored, as map_server ignores them (map_saver
    and other tools add some, e.g. ``saved_by``), with a warning that names them; a key
    that looks like a misspelt one of ``allowed`` is an error, since map_server would
    then fall back to a default (or refuse the map) and the map would load differently
    from what its author meant."""
    import warnings

    extra = sorted(str(k) for k in set(meta) - allowed)
    missing = allowed - set(meta)
    for key in extra:
        hint = did_you_mean(key, missing)  # a misspelling of a key the file also spells right is just extra
        if hint:
            raise GasbenchError(f"{yaml_path}: unknown key '{key}'{hint}; map_server reads {sorted(allowed)}")
    if extra:
        warnings.warn(f"{yaml_path}: ignoring key(s) {extra}, as map_server does", stacklevel=3)


def load_ros_map(yaml_path: str | Path, cell_size: float | None = None) -> OccupancyGrid:
    """Load a ROS map_server map (``map.yaml`` + PGM/PNG) with map_server's semantics.

    * ``occ = (maxval - v) / maxval`` for pixel value *v* (``v / maxval`` when ``negate``),
      colour channels averaged.  Note that a grey 205 pixel has occ = 0.196, so maps
      with ``free_thresh`` above that (e.g. 0.25) load their grey as *free*, exactly as
      map_server does.
    * ``trinary``: occupied if ``occ > occupied_thresh``, free if ``occ < free_thresh``,
      unknown otherwise (strict comparisons, as map_server).
    * ``scale``: as trinary, and pixels with alpha < 1 are unknown; the intermediate
      probabilities map_server would keep count as unknown for planning.
    * ``raw``: the pixel value *v* (0..255) is the occupancy value itself: above 100
      (255 is -1) it is unknown, ``v > 100*occupied_thresh`` occupied,
      ``v < 100*free_thresh`` free, else unknown.
    * Images with an alpha channel: in trinary mode alpha is averaged in with the
      colours, as map_server does; palette images are read as their colours.

    Args:
        yaml_path: the map's yaml file; ``image`` is relative to its folder.
        cell_size: planning cell size [m]; ``None`` keeps the map's resolution.
    """
    yaml_path = Path(yaml_path)
    if not yaml_path.exists():
        raise file_not_found(yaml_path, "map yaml")
    meta = read_yaml(yaml_path, "map yaml")
    if not isinstance(meta, dict):
        raise GasbenchError(f"{yaml_path}: expected a mapping with keys image, resolution, origin")
    allowed = {"image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode"}
    _check_extra_keys(yaml_path, meta, allowed)  # first: 'resolutoin' is a misspelling, not a missing key
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise GasbenchError(f"{yaml_path}: missing key '{key}' (required: image, resolution, origin)")
    mode = str(meta.get("mode", "trinary"))
    if mode not in ("trinary", "scale", "raw"):
        raise GasbenchError(f"{yaml_path}: mode '{mode}' not one of trinary, scale, raw")

    def number(key: str, default: float | None = None) -> float:
        return require_finite(f"{yaml_path}: {key}", meta.get(key, default))

    res = number("resolution")
    if res <= 0:
        raise GasbenchError(f"{yaml_path}: resolution = {meta['resolution']!r} must be > 0 (metres per pixel)")
    raw_origin = meta["origin"]
    if not isinstance(raw_origin, (list, tuple)) or len(raw_origin) not in (2, 3):
        raise GasbenchError(f"{yaml_path}: origin = {raw_origin!r}; expected [x, y, yaw] in metres and radians")
    origin = [require_finite(f"{yaml_path}: origin", v) for v in raw_origin]
    raw_negate = meta.get("negate", 0)
    if raw_negate not in (0, 1, True, False):
        raise GasbenchError(f"{yaml_path}: negate = {raw_negate!r}; expected 0 or 1")
    negate = bool(raw_negate)
    occ_th = number("occupied_thresh", 0.65)
    free_th = number("free_thresh", 0.196)
    if len(origin) == 3 and abs(origin[2]) > 1e-6:  # a saver's round-off (1e-7 rad) is no rotation
        raise GasbenchError(f"{yaml_path}: rotated maps (origin yaw {origin[2]}) are not supported; use yaw 0 "
                            "(rotate the image and origin so that the map's x axis runs east)")
    if not 0 <= free_th <= occ_th <= 1:
        raise GasbenchError(
            f"{yaml_path}: need 0 <= free_thresh ({free_th}) <= occupied_thresh ({occ_th}) <= 1"
        )
    if not isinstance(meta["image"], str) or not meta["image"]:
        raise GasbenchError(f"{yaml_path}: image = {meta['image']!r}; expected the image file's name (a string)")
    image_path = (yaml_path.parent / meta["image"]).resolve()
    if not image_path.exists():
        raise file_not_found(image_path, "image", where=yaml_path, value=meta["image"])
    pixels, full, alpha = _read_image(image_path, with_alpha=mode == "trinary")
    if mode == "raw":
        value = np.rint(pixels * (255.0 / full))
        unknown = value > 100  # 255 (-1) and anything that is no percentage, as nav2
        occupied = (value / 100 > occ_th) & ~unknown  # strict, as map_server (100 * 0.29 is 28.999...)
        free = (value / 100 < free_th) & ~unknown
    else:
        # map_server: occ = (255 - v) / 255, or v / 255 when negated
        occ = pixels / full if negate else (full - pixels) / full
        occupied = occ > occ_th
        free = occ < free_th
        if mode == "scale" and alpha is not None:
            transparent = alpha < 1.0
            occupied &= ~transparent
            free &= ~transparent
    unknown = ~(occupied | free)
    grid = OccupancyGrid(
        occupied=occupied[::-1], unknown=unknown[::-1], cell_size=res,
        origin=(origin[0], origin[1]), source=str(yaml_path),
    )
    if cell_size is None:
        return grid
    try:
        return resample(grid, cell_size)
    except GasbenchError as exc:  # every message of this function names its map file
        raise GasbenchError(f"{yaml_path}: {exc}") from None


def save_ros_map(grid: OccupancyGrid, directory: str | Path, name: str = "grid") -> Path:
    """Write ``DIR/NAME.yaml`` + ``DIR/NAME.pgm`` (trinary, P5) and return the yaml path.

    Loading the result with :func:`load_ros_map` gives back the same grid exactly.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    img = np.full(grid.shape, PGM_FREE, dtype=np.uint8)
    img[grid.unknown] = PGM_UNKNOWN
    img[grid.occupied] = PGM_OCCUPIED
    img = img[::-1]
    pgm = directory / f"{name}.pgm"
    header = f"P5\n{img.shape[1]} {img.shape[0]}\n255\n".encode()
    pgm.write_bytes(header + img.tobytes())
    meta = {
        "image": pgm.name,
        "mode": "trinary",
        "resolution": grid.cell_size,
        "origin": [grid.origin[0], grid.origin[1], 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    out = directory / f"{name}.yaml"
    out.write_text(yaml.safe_dump(meta, sort_keys=False))
    return out


# -- resampling ----------------------------------------------------------------------

def _cell_ranges(n_pixels: int, res: float, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Pixel index ranges [lo, hi) overlapping each planning cell along one axis."""
    ratio = cell / res
    n_cells = max(1, math.ceil(n_pixels / ratio - 1e-9))
    c = np.arange(n_cells)
    eps = 1e-9
    lo = np.floor(c * ratio + eps).astype(int)
    hi = np.minimum(np.ceil((c + 1) * ratio - eps).astype(int), n_pixels)
    return lo, hi


def resample(grid: OccupancyGrid, cell_size: float) -> OccupancyGrid:
    """Resample to planning cells of ``cell_size`` [m] (>= the map's resolution).

    A planning cell is occupied if any map pixel overlapping it is occupied, unknown if
    none is occupied but one is unknown, and free otherwise.  For a non-integer ratio a
    pixel straddling two planning cells counts in both (conservative).  The planning
    grid starts at the map origin; where the map's extent is not a whole number of
    planning cells, the last row/column covers the remaining pixels only.
    """
    res = grid.cell_size
    if cell_size < res - 1e-12:
        raise GasbenchError(
            f"cell size {cell_size} m is below the map resolution {res} m; choose a cell size >= {res}"
        )
    if abs(cell_size - res) < 1e-12:
        return grid
    rlo, rhi = _cell_ranges(grid.shape[0], res, cell_size)
    clo, chi = _cell_ranges(grid.shape[1], res, cell_size)

    def any_in(layer: np.ndarray) -> np.ndarray:
        s = np.zeros((layer.shape[0] + 1, layer.shape[1] + 1), dtype=np.int64)
        s[1:, 1:] = layer.astype(np.int64).cumsum(0).cumsum(1)
        total = s[rhi][:, chi] - s[rlo][:, chi] - s[rhi][:, clo] + s[rlo][:, clo]
        return total > 0

    occupied = any_in(grid.occupied)
    unknown = any_in(grid.unknown) & ~occupied
    return OccupancyGrid(occupied, unknown, cell_size, grid.origin, source=f"{grid.source}@{cell_size}m")


# -- ASCII and generated maps --------------------------------------------------------

def from_ascii(text: str, cell_size: float = 1.0, origin: Sequence[float] = (0.0, 0.0)) -> OccupancyGrid:
    """Grid from text: ``#`` occupied, ``.`` free, ``?`` unknown; the first line is the top.

    Blank leading/trailing lines and surrounding spaces are ignored.
    """
    lines = [ln.strip() for ln in text.strip("\n").splitlines() if ln.strip()]
    if not lines:
        raise GasbenchError("ASCII map is empty")
    width = len(lines[0])
    for i, ln in enumerate(lines):
        if len(ln) != width:
            raise GasbenchError(f"ASCII map line {i + 1} has {len(ln)} characters, line 1 has {width}")
        bad = set(ln) - set("#.?")
        if bad:
            raise GasbenchError(f"ASCII map line {i + 1}: character {sorted(bad)[0]!r} not one of '#', '.', '?'")
    chars = np.array([list(ln) for ln in lines])[::-1]
    return OccupancyGrid(chars == "#", chars == "?", cell_size, tuple(origin), source="ascii")


def random_map(
    n: int,
    obstacle_fraction: float = 0.1,
    seed: int = 0,
    cell_size: float = 1.0,
    connected: bool = True,
    max_tries: int = 1000,
) -> OccupancyGrid:
    """The paper's random maps (§V-A): ``n x n`` cells, ``round(fraction*n*n)`` occupied.

    Obstacle cells are drawn uniformly without replacement from ``default_rng(seed)``.
    With ``connected`` the draw is repeated (same generator, so still deterministic)
    until the free cells form one 4-connected region, as a robot must reach them all.
    """
    if n < 1:
        raise GasbenchError(f"random map size must be >= 1, got {n}")
    if not 0 <= obstacle_fraction < 1:
        raise GasbenchError(f"obstacle fraction must be in [0, 1), got {obstacle_fraction}")
    rng = np.random.default_rng(seed)
    k = round(obstacle_fraction * n * n)
    for _ in range(max_tries):
        occ = np.zeros(n * n, dtype=bool)
        occ[rng.choice(n * n, size=k, replace=False)] = True
        occ = occ.reshape(n, n)
        source = f"random(n={n}, p={obstacle_fraction}, seed={seed})"
        grid = OccupancyGrid(occ, np.zeros_like(occ), cell_size, source=source)
        if not connected or grid.free_components()[1] <= 1:
            return grid
    raise GasbenchError(f"no connected random {n}x{n} map with {k} obstacles in {max_tries} draws (seed {seed})")


def three_by_three_maps(cell_size: float = 1.0) -> dict[str, OccupancyGrid]:
    """The three unique 3x3 maps with one obstacle (paper §V-A): corner, edge, centre."""
    maps = {}
    for name, (r, c) in {"corner": (0, 0), "edge": (0, 1), "centre": (1, 1)}.items():
        occ = np.zeros((3, 3), dtype=bool)
        occ[r, c] = True
        maps[name] = OccupancyGrid(occ, np.zeros_like(occ), cell_size, source=f"3x3-{name}")
    return maps
