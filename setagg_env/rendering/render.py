"""Pygame drawing of set-aggregation scenes from plain numpy arrays (knows no environment).

In the style of Gymnasium's classic-control renderers: :class:`Renderer` draws a
:class:`Frame` (agent positions, target-set outlines, the intersection X_0,
communication edges, trails, ...) either into a window (``"human"``) or into a fresh
``uint8 (height, width, 3)`` array (``"rgb_array"``, works headless).
:func:`save_video` writes such arrays to ``.gif`` (or ``.mp4`` with ``imageio-ffmpeg``).

World coordinates are 2-D with the y axis pointing up; x and y share one scale.
"""

from __future__ import annotations

import colorsys
import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from setagg_env._validate import as_array, choice, positive, positive_int

__all__ = ["RENDER_MODES", "Frame", "Renderer", "agent_colors", "save_video"]

RENDER_MODES: tuple[str, ...] = ("human", "rgb_array")

# tab10 then tab20's light half, without the reds (red marks collisions) and the greys
# (grey is for edges and shared sets).
_PALETTE = np.array(
    [
        (31, 119, 180), (255, 127, 14), (44, 160, 44), (148, 103, 189), (140, 86, 75),
        (227, 119, 194), (188, 189, 34), (23, 190, 207), (174, 199, 232), (255, 187, 120),
        (152, 223, 138), (197, 176, 213), (196, 156, 148), (247, 182, 210), (219, 219, 141),
        (158, 218, 229),
    ],
    dtype=np.float64,
)  # fmt: skip
_BACKGROUND = np.array((255.0, 255.0, 255.0))
_X0_FILL = np.array((40.0, 170.0, 60.0))
_X0_ALPHA = 0.3
_X0_EDGE = (20, 130, 40)
_EDGE = (160, 160, 160)
_SHARED_SET = (165, 165, 165)
_COLLIDED = (230, 0, 0)
_AGENT_BORDER = (40, 40, 40)
_TEXT = (20, 20, 20)
_MIN_AGENT_PX = 4.0  # smallest disk radius in pixels
_MARGIN = 0.1  # auto-fit margin, fraction of the scene span
_EXPAND_RATE = 0.25  # fraction of the remaining gap closed per frame when the view grows
_TRAIL_CHUNKS = 6  # a trail is drawn as this many polylines of increasing strength
_COORD_LIMIT = 1e5  # clip pixel coordinates (far off-screen points) to keep pygame happy


def _import_pygame() -> Any:
    """Import pygame lazily, with an install hint if it is missing."""
    try:
        import pygame
    except ImportError as exc:  # pragma: no cover - pygame is a dependency
        raise ImportError(
            "rendering needs the `pygame` package: run `pip install pygame` "
            '(or `pip install "setagg-env"` which depends on it)'
        ) from exc
    return pygame


def _blend(color: np.ndarray, amount: float | np.ndarray) -> np.ndarray:
    """``amount`` of ``color`` over the background (``amount=1`` is the color itself)."""
    amount = np.asarray(amount, dtype=np.float64)[..., None]
    return amount * color + (1.0 - amount) * _BACKGROUND


def _rgb(c: np.ndarray) -> tuple[int, int, int]:
    return (int(round(c[0])), int(round(c[1])), int(round(c[2])))


_X0_COLOR = _rgb(_blend(_X0_FILL, _X0_ALPHA))


def agent_colors(n: int) -> np.ndarray:
    """``(n, 3) uint8`` distinct agent colors (tab10/tab20-like, never red or grey)."""
    n = positive_int("n", n, minimum=0)
    if n <= len(_PALETTE):
        return _PALETTE[:n].round().astype(np.uint8)
    # Many agents: evenly spaced hues away from red, alternating two lightness levels.
    hues = 25.0 / 360.0 + (310.0 / 360.0) * np.arange(n) / n
    cols = [colorsys.hls_to_rgb(h, 0.42 if k % 2 == 0 else 0.62, 0.75) for k, h in enumerate(hues)]
    return (np.array(cols) * 255.0).round().astype(np.uint8)


def _points(name: str, value: Any) -> np.ndarray:
    """A finite float array of shape ``(K, 2)``."""
    return as_array(name, value, shape=(None, 2))


@dataclass
class Frame:
    """One scene to draw; all coordinates in world units (2-D, y up).

    ``set_outlines`` holds one closed polyline per agent (or none); the same array
    object (or equal arrays) may serve several agents and is then drawn once.
    ``trails`` may contain NaN rows (e.g. an unfilled history buffer); they are skipped.
    """

    positions: np.ndarray
    set_outlines: list[np.ndarray] = field(default_factory=list)
    x0_outline: np.ndarray | None = None
    edges: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    safety_radius: float | None = None
    sensing_radius: float | None = None
    trails: np.ndarray | None = None
    text: str = ""
    collided: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.positions = _points("positions", self.positions)
        n = len(self.positions)
        outlines = list(self.set_outlines) if self.set_outlines is not None else []
        if len(outlines) not in (0, n):
            raise ValueError(
                f"set_outlines must hold one outline per agent ({n}) or none, got {len(outlines)}"
            )
        self.set_outlines = [_points(f"set_outlines[{i}]", o) for i, o in enumerate(outlines)]
        if self.x0_outline is not None:
            self.x0_outline = _points("x0_outline", self.x0_outline)
        edges = np.asarray(self.edges)
        if edges.size == 0:
            edges = np.zeros((0, 2), dtype=np.int64)
        elif edges.ndim != 2 or edges.shape[1] != 2 or not np.issubdtype(edges.dtype, np.integer):
            raise ValueError(
                f"edges must be an integer array of shape (E, 2), got {edges.dtype} {edges.shape}"
            )
        elif edges.min() < 0 or edges.max() >= n:
            raise ValueError(f"edges must index agents 0..{n - 1}, got {edges!r}")
        self.edges = edges
        if self.safety_radius is not None:
            self.safety_radius = positive("safety_radius", self.safety_radius, strict=False)
        if self.sensing_radius is not None:
            self.sensing_radius = positive("sensing_radius", self.sensing_radius, strict=False)
        if self.trails is not None:
            trails = np.asarray(self.trails, dtype=np.float64)
            if trails.ndim != 3 or trails.shape[1:] != (n, 2):
                raise ValueError(f"trails must have shape (T, {n}, 2), got {trails.shape}")
            if np.any(np.isinf(trails)):
                raise ValueError("trails must be finite (NaN marks missing points), got inf")
            self.trails = trails
        self.text = str(self.text)
        if self.collided is not None:
            collided = np.asarray(self.collided)
            if collided.shape != (n,) or collided.dtype != np.bool_:
                raise ValueError(
                    f"collided must be a bool array of shape ({n},), "
                    f"got {collided.dtype} {collided.shape}"
                )
            self.collided = collided


class Renderer:
    """Draws :class:`Frame` objects with pygame.

    ``render_mode="rgb_array"``: :meth:`render` returns a fresh ``uint8 (height, width, 3)``
    array (headless: the SDL video driver defaults to ``dummy``). ``render_mode="human"``:
    draws into a window, ticks a clock at ``fps`` and returns ``None``.

    ``bounds=(xmin, xmax, ymin, ymax)`` fixes the world view; ``None`` fits the first frame
    (positions, set outlines, X_0, trails) with a margin, then keeps the view fixed unless agents
    leave it, in which case it grows smoothly over a few frames. x and y share one scale;
    the view is centred, so one axis may show more than ``bounds``.
    """

    def __init__(
        self,
        render_mode: str,
        width: int = 600,
        height: int = 600,
        fps: int = 30,
        bounds: tuple[float, float, float, float] | None = None,
    ) -> None:
        self.render_mode = choice("render_mode", render_mode, RENDER_MODES)
        self.width = positive_int("width", width)
        self.height = positive_int("height", height)
        self.fps = positive_int("fps", fps)
        self._auto = bounds is None
        self._bounds: np.ndarray | None = None
        self._target: np.ndarray | None = None
        if bounds is not None:
            b = as_array("bounds", bounds, shape=(4,))
            if not (b[0] < b[1] and b[2] < b[3]):
                raise ValueError(
                    f"bounds must be (xmin, xmax, ymin, ymax) with min < max, got {bounds!r}"
                )
            self._bounds = b.copy()
            self._target = b.copy()
        if self.render_mode == "rgb_array":
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        self._pg = _import_pygame()
        self._surface: Any = None
        self._window: Any = None
        self._clock: Any = None
        self._font: Any = None
        self._font_failed = False
        self._text_cache: dict[str, Any] = {}
        self._pal: dict[str, list] = {"agent": []}
        self._scale = 1.0
        self._center = np.zeros(2)

    # ------------------------------------------------------------------ view
    @property
    def bounds(self) -> tuple[float, float, float, float] | None:
        """Current world view ``(xmin, xmax, ymin, ymax)`` (``None`` before the first frame)."""
        return None if self._bounds is None else tuple(float(v) for v in self._bounds)

    def world_to_pixel(self, points: np.ndarray) -> np.ndarray:
        """World ``(..., 2)`` -> pixel ``(..., 2)`` float (column, row); row 0 is the top."""
        p = np.asarray(points, dtype=np.float64)
        out = np.empty_like(p)
        out[..., 0] = 0.5 * self.width + self._scale * (p[..., 0] - self._center[0])
        out[..., 1] = 0.5 * self.height - self._scale * (p[..., 1] - self._center[1])
        return np.clip(out, -_COORD_LIMIT, _COORD_LIMIT, out=out)

    def _update_view(self, frame: Frame) -> None:
        r = frame.safety_radius or 0.0
        pos = frame.positions
        if self._bounds is None:
            parts = [pos, *frame.set_outlines]
            if frame.x0_outline is not None:
                parts.append(frame.x0_outline)
            if frame.trails is not None:
                tr = frame.trails.reshape(-1, 2)
                parts.append(tr[np.isfinite(tr).all(axis=1)])
            pts = np.concatenate([p for p in parts if len(p)] or [np.zeros((1, 2))])
            lo, hi = pts.min(axis=0) - r, pts.max(axis=0) + r
            span = max(float(np.max(hi - lo)), 1e-9)
            pad = _MARGIN * span if span > 1e-9 else 1.0
            self._bounds = np.array([lo[0] - pad, hi[0] + pad, lo[1] - pad, hi[1] + pad])
            self._target = self._bounds.copy()
        elif self._auto and len(pos):
            b, t = self._bounds, self._target
            lo, hi = pos.min(axis=0) - r, pos.max(axis=0) + r
            inset = 0.02 * max(b[1] - b[0], b[3] - b[2])
            if (
                lo[0] < t[0] + inset
                or hi[0] > t[1] - inset
                or lo[1] < t[2] + inset
                or hi[1] > t[3] - inset
            ):
                pad = _MARGIN * max(t[1] - t[0], t[3] - t[2])
                t[0], t[2] = min(t[0], lo[0] - pad), min(t[2], lo[1] - pad)
                t[1], t[3] = max(t[1], hi[0] + pad), max(t[3], hi[1] + pad)
            gap = t - b
            if np.any(gap != 0.0):
                b += gap if np.max(np.abs(gap)) < 1e-3 * (t[1] - t[0]) else _EXPAND_RATE * gap
        b = self._bounds
        self._scale = min(self.width / (b[1] - b[0]), self.height / (b[3] - b[2]))
        self._center = np.array([0.5 * (b[0] + b[1]), 0.5 * (b[2] + b[3])])

    # --------------------------------------------------------------- drawing
    def _palette(self, n: int) -> dict[str, list]:
        """Per-agent color tuples (agent, light set outline, faint circle, trail shades)."""
        if len(self._pal["agent"]) != n:
            c = agent_colors(n).astype(np.float64)
            strength = 0.12 + 0.68 * np.arange(1, _TRAIL_CHUNKS + 1) / _TRAIL_CHUNKS
            trail = _blend(c[:, None, :], strength[None, :])  # (n, chunks, 3)
            self._pal = {
                "agent": [_rgb(x) for x in c],
                "light": [_rgb(x) for x in _blend(c, 0.45)],
                "faint": [_rgb(x) for x in _blend(c, 0.4)],
                "trail": [[_rgb(x) for x in row] for row in trail],
            }
        return self._pal

    def _text_surface(self, text: str) -> Any:
        """Rendered text (cached), or ``None`` if pygame has no usable font."""
        if self._font is None and not self._font_failed:
            try:
                self._pg.font.init()
                self._font = self._pg.font.Font(None, max(12, self.height // 32))
            except Exception:  # text is optional decoration
                self._font_failed = True
        if self._font is None:
            return None
        surf = self._text_cache.get(text)
        if surf is None:
            if len(self._text_cache) > 256:
                self._text_cache.clear()
            surf = self._font.render(text, True, _TEXT)
            self._text_cache[text] = surf
        return surf

    def _draw_scale_bar(self, surf: Any) -> None:
        pg = self._pg
        target = 0.2 * self.width / self._scale
        exp = 10.0 ** math.floor(math.log10(target))
        length = max(m for m in (1.0, 2.0, 5.0) if m * exp <= target) * exp
        px = length * self._scale
        x0, y0 = 12.0, self.height - 12.0
        pg.draw.line(surf, _TEXT, (x0, y0), (x0 + px, y0), 2)
        pg.draw.line(surf, _TEXT, (x0, y0 - 4), (x0, y0 + 1), 2)
        pg.draw.line(surf, _TEXT, (x0 + px, y0 - 4), (x0 + px, y0 + 1), 2)
        label = self._text_surface(f"{length:g}")
        if label is not None:
            surf.blit(label, (x0 + 0.5 * px - 0.5 * label.get_width(), y0 - 4 - label.get_height()))

    def _draw(self, surf: Any, frame: Frame) -> None:
        pg = self._pg
        n = len(frame.positions)
        pal = self._palette(n)
        surf.fill(_rgb(_BACKGROUND))

        # X_0: translucent green fill (blended over the background, drawn first so that
        # everything else stays visible on top of it).
        x0 = frame.x0_outline
        if x0 is not None and len(x0) >= 3:
            x0_px = self.world_to_pixel(x0).tolist()
            pg.draw.polygon(surf, _X0_COLOR, x0_px)

        # Target sets, each distinct outline once.
        owners: dict[Any, list[int]] = {}
        outlines: dict[Any, np.ndarray] = {}
        key_of_id: dict[int, Any] = {}
        for i, o in enumerate(frame.set_outlines):
            key = key_of_id.get(id(o))
            if key is None:
                key = key_of_id[id(o)] = (o.shape, o.tobytes())
            outlines.setdefault(key, o)
            owners.setdefault(key, []).append(i)
        for key, o in outlines.items():
            if len(o) < 2:
                continue
            idx = owners[key]
            color = pal["light"][idx[0]] if len(idx) == 1 else _SHARED_SET
            pg.draw.lines(surf, color, True, self.world_to_pixel(o).tolist(), 1)
        if x0 is not None and len(x0) >= 2:
            pg.draw.lines(surf, _X0_EDGE, True, x0_px, 2)

        if n == 0:
            self._draw_overlay(surf, frame)
            return
        pos_px = self.world_to_pixel(frame.positions)
        pos_list = pos_px.tolist()

        # Communication edges.
        for i, j in frame.edges.tolist():
            pg.draw.line(surf, _EDGE, pos_list[i], pos_list[j], 2)

        # Trails: oldest part faint, newest strong, ending at the current position.
        if frame.trails is not None and len(frame.trails):
            self._draw_trails(surf, frame, pal["trail"])

        # Sensing circles (faint) and agents.
        if frame.sensing_radius:
            rs = frame.sensing_radius * self._scale
            if rs >= 1.0:
                for k in range(n):
                    pg.draw.circle(surf, pal["faint"][k], pos_list[k], rs, 1)
        r_px = max((frame.safety_radius or 0.0) * self._scale, _MIN_AGENT_PX)
        collided = frame.collided if frame.collided is not None else np.zeros(n, dtype=bool)
        border = r_px >= 4.0
        for k in range(n):
            color = _COLLIDED if collided[k] else pal["agent"][k]
            pg.draw.circle(surf, color, pos_list[k], r_px)
            if border:
                pg.draw.circle(surf, _AGENT_BORDER, pos_list[k], r_px + 1.0, 1)
        self._draw_overlay(surf, frame)

    def _draw_trails(self, surf: Any, frame: Frame, shades: list[list[tuple]]) -> None:
        pg = self._pg
        trails = np.concatenate([frame.trails, frame.positions[None]], axis=0)  # (P, n, 2)
        px = self.world_to_pixel(trails)
        finite = bool(np.all(np.isfinite(trails)))
        n_pts = len(trails)
        chunks = min(_TRAIL_CHUNKS, n_pts - 1)
        if chunks < 1:
            return
        cuts = np.linspace(0, n_pts - 1, chunks + 1).round().astype(int)
        per_agent = px.transpose(1, 0, 2)  # (n, P, 2)
        for k in range(len(frame.positions)):
            pts_k = per_agent[k]
            if not finite:
                keep = np.isfinite(trails[:, k]).all(axis=1)
                pts_k = pts_k[keep]
                if len(pts_k) < 2:
                    continue
                kc = min(_TRAIL_CHUNKS, len(pts_k) - 1)
                cuts_k = np.linspace(0, len(pts_k) - 1, kc + 1).round().astype(int)
                shade_idx = range(_TRAIL_CHUNKS - kc, _TRAIL_CHUNKS)
            else:
                cuts_k, shade_idx = cuts, range(_TRAIL_CHUNKS - chunks, _TRAIL_CHUNKS)
            pts = pts_k.tolist()
            for c, s in enumerate(shade_idx):
                seg = pts[cuts_k[c] : cuts_k[c + 1] + 1]
                if len(seg) >= 2:
                    pg.draw.lines(surf, shades[k][s], False, seg, 2)

    def _draw_overlay(self, surf: Any, frame: Frame) -> None:
        self._draw_scale_bar(surf)
        if frame.text:
            label = self._text_surface(frame.text)
            if label is not None:
                surf.blit(label, (8, 6))

    # ------------------------------------------------------------------- API
    def render(self, frame: Frame) -> np.ndarray | None:
        """Draw ``frame``; ``rgb_array``: a fresh ``uint8 (height, width, 3)``, ``human``: ``None``."""
        if not isinstance(frame, Frame):
            raise ValueError(f"frame must be a Frame, got {type(frame).__name__}")
        pg = self._pg
        if self._surface is None:
            # 24-bit RGB byte order: the pixel buffer is the image, read with one copy.
            # (pygame 2.6's anti-aliased draw.aaline(s) segfaults on 24-bit surfaces, so
            # nothing here uses them.)
            self._surface = pg.Surface(
                (self.width, self.height), 0, 24, (0xFF, 0xFF00, 0xFF0000, 0)
            )
        self._update_view(frame)
        self._draw(self._surface, frame)
        if self.render_mode == "human":
            if self._window is None:
                pg.display.init()
                pg.display.set_caption("setagg_env")
                self._window = pg.display.set_mode((self.width, self.height))
                self._clock = pg.time.Clock()
            self._window.blit(self._surface, (0, 0))
            pg.event.pump()
            pg.display.flip()
            self._clock.tick(self.fps)
            return None
        pitch = self._surface.get_pitch()
        buf = self._surface.get_buffer()
        try:
            data = np.frombuffer(bytearray(buf), dtype=np.uint8)
        finally:
            del buf  # unlock the surface
        img = data.reshape(self.height, pitch)[:, : 3 * self.width].reshape(
            self.height, self.width, 3
        )
        return img if img.flags.c_contiguous else np.ascontiguousarray(img)

    def close(self) -> None:
        """Close the window (if any); safe to call twice. A later render reopens it."""
        if self._window is not None:
            self._pg.display.quit()
            self._window = None
            self._clock = None
        self._surface = None


def save_video(frames: list[np.ndarray], path: str, fps: int = 30) -> None:
    """Write ``uint8 (H, W, 3)`` frames to ``path``: ``.gif`` (pillow) or ``.mp4`` (imageio-ffmpeg).

    GIF frame times are rounded to 10 ms, and pillow merges identical consecutive frames
    (adding up their durations).
    """
    fps = positive_int("fps", fps)
    if len(frames) == 0:
        raise ValueError("frames must hold at least one frame, got none")
    stack = np.asarray(frames)
    if stack.ndim != 4 or stack.shape[-1] != 3 or stack.dtype != np.uint8:
        raise ValueError(
            f"frames must be uint8 arrays of one shape (H, W, 3), got {stack.dtype} {stack.shape[1:]}"
        )
    ext = os.path.splitext(str(path))[1].lower()
    import imageio.v3 as iio

    if ext == ".gif":
        iio.imwrite(path, stack, extension=".gif", duration=1000.0 / fps, loop=0)
    elif ext == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError as exc:
            raise ImportError(
                "writing .mp4 needs the `imageio-ffmpeg` package (pip install imageio-ffmpeg); "
                "or save as .gif instead"
            ) from exc
        import imageio.v2 as iio2

        # yuv420p needs even sizes; macro_block_size=2 pads odd ones by one pixel.
        with iio2.get_writer(path, fps=fps, codec="libx264", macro_block_size=2) as writer:
            for f in stack:
                writer.append_data(f)
    else:
        raise ValueError(f"path must end in .gif or .mp4, got {path!r}")
