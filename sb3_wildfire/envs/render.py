"""Frames of one forest: an RGB picture (vegetation, fire, burned ground, temperature, drones) and text."""

from __future__ import annotations

import itertools
import os
from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np

from sb3_wildfire.common.extras import MissingExtraError
from sb3_wildfire.common.files import atomic_write
from sb3_wildfire.common.validation import check_float, check_int
from sb3_wildfire.envs.forest import BURNED, BURNING, HEALTHY

__all__ = [
    "FPS_RANGE",
    "MAX_PANEL_PIXELS",
    "VIDEO_FORMATS",
    "ansi_frame",
    "check_fps",
    "check_video_path",
    "legend",
    "montage",
    "overlay",
    "rgb_frame",
    "save_gif",
    "save_video",
]

_LIGHT_GREEN = np.array([214, 232, 160], dtype=np.float64)
_DARK_GREEN = np.array([24, 94, 32], dtype=np.float64)
_FIRE = np.array([255, 96, 0], dtype=np.uint8)
_ASH = np.array([60, 52, 48], dtype=np.uint8)
_DRONE = np.array([30, 144, 255], dtype=np.uint8)
_DRONE_EDGE = np.array([255, 255, 255], dtype=np.uint8)
_SEPARATOR = np.array([255, 255, 255], dtype=np.uint8)
_WATER = np.array([70, 130, 200], dtype=np.float64)
#: Widest panel (forest or temperature) of :func:`rgb_frame` at its default scale, in pixels: larger grids
#: are drawn in blocks of cells, so a frame of grid 1024 is about 1.4 MB rather than 100 MB.
MAX_PANEL_PIXELS = 768


def _heat_colours(level: np.ndarray) -> np.ndarray:
    """Colour ``level`` in [0, 1] on a black-red-yellow-white ramp (an infrared camera's palette)."""
    level = np.clip(level, 0.0, 1.0)[..., None]
    stops = np.array([[0, 0, 0], [180, 0, 0], [255, 200, 0], [255, 255, 255]], dtype=np.float64)
    position = level * (len(stops) - 1)
    low = np.clip(np.floor(position).astype(int), 0, len(stops) - 2)
    frac = position - low
    colours = stops[low[..., 0]] * (1 - frac) + stops[low[..., 0] + 1] * frac
    return colours.astype(np.uint8)


def _drone_mask(scale: int) -> tuple[np.ndarray, np.ndarray]:
    """Return a diamond filling the cell (its outline and its inside), as boolean ``(scale, scale)`` masks."""
    centre = (scale - 1) / 2
    rows, cols = np.mgrid[0:scale, 0:scale]
    distance = np.abs(rows - centre) + np.abs(cols - centre)
    outer = distance <= centre + 0.5
    inner = distance <= centre - max(scale / 10, 1.0)
    return outer & ~inner, inner


def _draw_drones(panel: np.ndarray, positions: np.ndarray, scale: int) -> None:
    """Draw a blue diamond with a white rim on each drone's cell."""
    rim, body = _drone_mask(scale)
    for row, col in positions:
        cell = panel[row * scale : (row + 1) * scale, col * scale : (col + 1) * scale]
        cell[rim] = _DRONE_EDGE
        cell[body] = _DRONE


def rgb_frame(
    cells: np.ndarray,
    density: np.ndarray,
    temperature: np.ndarray,
    positions: np.ndarray,
    max_temperature: float,
    scale: int | None = None,
    *,
    wind: tuple[float, float] | None = None,
    moisture: np.ndarray | None = None,
    elevation: np.ndarray | None = None,
) -> np.ndarray:
    """Return two panels side by side, ``(H, 2W + gap, 3)`` uint8.

    Each cell is ``scale`` pixels wide (default: 384 / ``grid_size``, at least 4). A grid whose panels would
    be wider than :data:`MAX_PANEL_PIXELS` at 4 pixels a cell is drawn in square blocks of cells instead
    (with the default ``scale``): a block is burning where any of its cells burns, burned where most of
    them are, and shows its cells' mean density and hottest temperature.

    Left, the forest: healthy cells shaded from light (sparse) to dark green (dense) vegetation, burning
    cells orange, burned cells dark grey. Right, the temperature field (black cold, through red and
    yellow, to white at ``max_temperature``). Drones are blue diamonds on both. With weather on, damp
    healthy cells are tinted blue (``moisture``), higher ground is lighter and the relief shaded
    (``elevation``), and a white arrow in the forest panel's top-left corner points where the wind blows
    (``wind``: speed in m/s and direction in degrees; its length grows with the speed).
    """
    if scale is None and cells.shape[0] * 4 > MAX_PANEL_PIXELS:  # a large grid: blocks of cells, one pixel each
        block = -(-cells.shape[0] * 4 // MAX_PANEL_PIXELS)
        cells, density, temperature, positions, moisture, elevation = _block_reduce(
            block, cells, density, temperature, positions, moisture, elevation
        )
    size = cells.shape[0]
    scale = scale if scale is not None else max(4, 384 // size)
    shade = density[..., None]
    forest = _LIGHT_GREEN * (1 - shade) + _DARK_GREEN * shade
    if elevation is not None:
        forest = _shade_relief(forest, elevation)
    if moisture is not None:
        forest = forest * (1 - 0.5 * moisture[..., None]) + _WATER * 0.5 * moisture[..., None]
    forest = forest.astype(np.uint8)
    forest[cells == BURNING] = _FIRE
    forest[cells == BURNED] = _ASH
    heat = _heat_colours(temperature / max_temperature)
    panels = []
    for image in (forest, heat):
        panel = np.repeat(np.repeat(image, scale, axis=0), scale, axis=1)
        _draw_drones(panel, positions, scale)
        panels.append(panel)
    if wind is not None and wind[0] > 0:
        _draw_wind(panels[0], *wind)
    gap = np.empty((size * scale, max(scale // 2, 2), 3), dtype=np.uint8)
    gap[:] = _SEPARATOR
    return np.concatenate([panels[0], gap, panels[1]], axis=1)


def _block_reduce(
    block: int,
    cells: np.ndarray,
    density: np.ndarray,
    temperature: np.ndarray,
    positions: np.ndarray,
    moisture: np.ndarray | None,
    elevation: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Return the maps of :func:`rgb_frame` over square blocks of ``block`` cells (edge cells repeated to fill)."""
    size = cells.shape[0]
    blocks = -(-size // block)
    pad = blocks * block - size

    def tiles(grid: np.ndarray) -> np.ndarray:
        padded = np.pad(grid, ((0, pad), (0, pad)), mode="edge")
        return padded.reshape(blocks, block, blocks, block).swapaxes(1, 2).reshape(blocks, blocks, block * block)

    states = tiles(cells)
    reduced = np.full((blocks, blocks), HEALTHY, dtype=cells.dtype)
    reduced[(states == BURNED).mean(axis=-1) >= 0.5] = BURNED
    reduced[(states == BURNING).any(axis=-1)] = BURNING

    def mean(grid: np.ndarray | None) -> np.ndarray | None:
        return None if grid is None else tiles(grid).mean(axis=-1)

    return (
        reduced,
        tiles(density).mean(axis=-1),
        tiles(temperature).max(axis=-1),
        np.asarray(positions) // block,
        mean(moisture),
        mean(elevation),
    )


def _shade_relief(colours: np.ndarray, elevation: np.ndarray) -> np.ndarray:
    """Lighten higher ground and shade slopes facing away from a light in the top left (a hillshade)."""
    span = float(elevation.max() - elevation.min())
    if span == 0:
        return colours
    height = (elevation - elevation.min()) / span
    slope_rows, slope_cols = np.gradient(height)
    light = np.clip(1.0 + 2.0 * (-slope_rows - slope_cols), 0.6, 1.3)
    return np.clip(colours * (0.85 + 0.3 * height)[..., None] * light[..., None], 0, 255)


def _draw_wind(panel: np.ndarray, speed: float, direction: float) -> None:
    """Draw a white arrow with a dark rim in the top-left corner, pointing where the wind blows."""
    radius = max(6, panel.shape[0] // 12)
    centre = np.array([1.3 * radius + 3, 1.3 * radius + 3])
    angle = np.deg2rad(direction)
    unit = np.array([-np.cos(angle), np.sin(angle)])  # (row, col)
    length = radius * min(1.0, 0.3 + speed / 15.0)
    tip, tail = centre + unit * length, centre - unit * length
    normal = np.array([unit[1], -unit[0]])
    points = [tail + (tip - tail) * t for t in np.linspace(0, 1, 4 * radius)]
    head = [tip - unit * radius * 0.5 * a + normal * radius * 0.4 * b for a in np.linspace(0, 1, radius) for b in (-a, a)]
    for colour, width in ((_ASH, 2), (_DRONE_EDGE, 1)):
        for row, col in [*points, *head]:
            r, c = int(np.rint(row)), int(np.rint(col))
            panel[max(r - width + 1, 0) : r + width, max(c - width + 1, 0) : c + width] = colour


def ansi_frame(cells: np.ndarray, positions: np.ndarray, step: int) -> str:
    """Return the grid as text, under a header line with the step and the cell counts.

    ``.`` is healthy, ``*`` burning, ``#`` burned, and a drone's index (mod 10) marks its cell (``@`` where
    several share one).
    """
    glyphs = np.array([".", "*", "#"])[cells]
    seen: dict[tuple[int, int], int] = {}
    for index, (row, col) in enumerate(positions):
        seen[(row, col)] = seen.get((row, col), 0) + 1
        glyphs[row, col] = str(index % 10) if seen[(row, col)] == 1 else "@"
    header = (
        f"step {step}: {np.count_nonzero(cells == BURNING)} burning, {np.count_nonzero(cells == BURNED)} burned, "
        f"{np.count_nonzero(cells == HEALTHY)} healthy"
    )
    return "\n".join([header, *("".join(row) for row in glyphs)]) + "\n"


def _pillow():
    try:
        from PIL import Image
    except ImportError as error:
        raise MissingExtraError(
            "writing images needs Pillow, a dependency of sb3-wildfire: pip install 'pillow>=10,<14'"
        ) from error
    return Image


#: The file formats :func:`save_video` writes, by suffix, and what each needs.
VIDEO_FORMATS = {".gif": "Pillow, a dependency", ".mp4": "imageio-ffmpeg, the `video` extra"}
_TEXT = (255, 255, 255)
_STRIP = (32, 32, 32)


def check_video_path(path: str | os.PathLike) -> str:
    """Return the suffix of ``path`` if :func:`save_video` can write it; raise ``ValueError`` or ``ImportError`` otherwise.

    Call it before playing a fire, so a wrong name fails at once, not after the fire.
    """
    suffix = os.path.splitext(os.fspath(path))[1].lower()
    if suffix not in VIDEO_FORMATS:
        allowed = " or ".join(f"{s} ({needs})" for s, needs in VIDEO_FORMATS.items())
        raise ValueError(f"the file must end in {allowed}, got {os.fspath(path)!r}")
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError as error:
            raise MissingExtraError(
                f"writing {os.fspath(path)!r} as MP4 needs imageio-ffmpeg: pip install 'sb3-wildfire[video]' (or write a .gif)"
            ) from error
    return suffix


def _text_strip(width: int, text: str, height: int = 16) -> np.ndarray:
    """Return a dark ``(height, width, 3)`` strip with ``text`` in white (Pillow's built-in font)."""
    from PIL import ImageDraw

    strip = _pillow().new("RGB", (width, height), _STRIP)
    ImageDraw.Draw(strip).text((4, 2), text, fill=_TEXT)
    return np.asarray(strip)


def overlay(frame: np.ndarray, text: str) -> np.ndarray:
    """Return ``frame`` under a header strip holding ``text`` (the step and score of a rendered fire, say)."""
    return np.concatenate([_text_strip(frame.shape[1], text), frame], axis=0)


def legend(width: int) -> np.ndarray:
    """Return a key to :func:`rgb_frame`'s colours, ``(H, width, 3)``, to put under a frame or a montage.

    Left panel: healthy vegetation from sparse (light) to dense (dark green), burning, burned, a drone.
    Right panel: temperature from 0 (black) through red and yellow to ``max_temperature`` (white).
    """
    from PIL import ImageDraw

    image = _pillow().new("RGB", (width, 34), (255, 255, 255))
    draw = ImageDraw.Draw(image)
    x = 4
    swatches: list[tuple[str, np.ndarray]] = [
        ("sparse", _LIGHT_GREEN),
        ("dense", _DARK_GREEN),
        ("burning", _FIRE),
        ("burned", _ASH),
        ("drone", _DRONE),
    ]
    for label, colour in swatches:
        draw.rectangle([x, 4, x + 10, 14], fill=tuple(int(c) for c in colour.tolist()), outline=(0, 0, 0))
        draw.text((x + 14, 3), label, fill=(0, 0, 0))
        x += 14 + int(draw.textlength(label)) + 10
    ramp_width = max(min(width - 8, 160), 16)
    ramp = _heat_colours(np.linspace(0.0, 1.0, ramp_width))
    strip = np.asarray(image).copy()
    strip[20:30, 4 : 4 + ramp_width] = ramp[None, :, :]
    image = _pillow().fromarray(strip)
    ImageDraw.Draw(image).text((8 + ramp_width, 19), "temperature (right panel): 0 to max_temperature", fill=(0, 0, 0))
    return np.asarray(image)


#: The frame rates :func:`save_video` writes, frames per second: a GIF holds each frame's duration in
#: hundredths of a second, in 16 bits (at most 655 s, at least 0.01 s).
FPS_RANGE = (0.01, 100.0)


def check_fps(fps: Any) -> float:
    """Return ``fps`` if :func:`save_video` can write it (a number in :data:`FPS_RANGE`), else raise ``ValueError``.

    Call it before playing a fire, so a wrong rate fails at once, not after the fire.
    """
    return check_float("fps", fps, *FPS_RANGE)


def _first(frames: Iterable[np.ndarray]) -> tuple[np.ndarray, Iterator[np.ndarray]]:
    """Return the first of ``frames`` and an iterator over the others; raise ``ValueError`` if there is none."""
    iterator = iter(frames)
    try:
        return next(iterator), iterator
    except StopIteration:
        raise ValueError("`frames` is empty: nothing to write") from None


def save_gif(frames: Iterable[np.ndarray], path: str | os.PathLike, fps: float = 10.0) -> None:
    """Write RGB ``frames`` to ``path`` as an animated GIF (with Pillow), atomically.

    ``frames`` may be any iterable, a generator among them: each frame is handed to Pillow as it comes
    (Pillow keeps a palette copy of each, one byte a pixel, until the file is written).
    """
    fps = check_fps(fps)
    image = _pillow()

    def write(tmp: object) -> None:
        first, others = _first(frames)
        rest = (image.fromarray(frame) for frame in others)
        image.fromarray(first).save(tmp, format="GIF", save_all=True, append_images=rest, duration=int(1000 / fps), loop=0)

    atomic_write(path, write)


def save_video(frames: Iterable[np.ndarray], path: str | os.PathLike, fps: float = 10.0) -> None:
    """Write RGB ``frames`` to ``path``, a GIF (Pillow) or an MP4 (H.264 through imageio-ffmpeg), by its suffix; atomically.

    ``frames`` may be any iterable, a generator among them; an MP4's frames go to the encoder as they come,
    so a video of any length needs the memory of one frame. ``fps`` is in :data:`FPS_RANGE`.
    """
    suffix = check_video_path(path)
    if suffix == ".gif":
        save_gif(frames, path, fps)
        return
    fps = check_fps(fps)
    import imageio_ffmpeg

    def write(tmp: object) -> None:
        first, others = _first(frames)
        height, width = first.shape[:2]
        even = (height + height % 2, width + width % 2)  # H.264 in yuv420p needs even sides
        writer = imageio_ffmpeg.write_frames(
            str(tmp), (even[1], even[0]), fps=fps, codec="libx264", pix_fmt_out="yuv420p", macro_block_size=1
        )
        writer.send(None)
        try:
            for frame in itertools.chain([first], others):
                padded = np.full((*even, 3), 255, dtype=np.uint8)
                padded[:height, :width] = frame
                writer.send(np.ascontiguousarray(padded))
        finally:
            writer.close()

    atomic_write(path, write)


def montage(frames: list[np.ndarray], columns: int = 2, gap: int = 6) -> np.ndarray:
    """Frames tiled row by row into one image, ``gap`` white pixels between tiles (blank tiles padded white)."""
    if not frames:
        raise ValueError("`frames` is empty")
    columns = check_int("columns", columns, 1)
    gap = check_int("gap", gap, 0)
    height, width, _ = frames[0].shape
    rows = -(-len(frames) // columns)
    canvas = np.full((rows * height + (rows - 1) * gap, columns * width + (columns - 1) * gap, 3), 255, dtype=np.uint8)
    for index, frame in enumerate(frames):
        row, col = divmod(index, columns)
        top, left = row * (height + gap), col * (width + gap)
        canvas[top : top + height, left : left + width] = frame
    return canvas
