"""Tests of setagg_env.rendering.render: pixels, shapes, colors, video writing."""

from __future__ import annotations

import os

os.environ["SDL_VIDEODRIVER"] = "dummy"
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import importlib.util  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("pygame")

from setagg_env.rendering.render import Frame, Renderer, agent_colors, save_video  # noqa: E402

BOUNDS = (-10.0, 10.0, -10.0, 10.0)


def square(cx: float, cy: float, h: float) -> np.ndarray:
    """Closed square outline ``(4, 2)`` of half-width ``h``."""
    return np.array([[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h]])


def pixel(r: Renderer, img: np.ndarray, xy: tuple[float, float]) -> np.ndarray:
    """The pixel of ``img`` at world point ``xy``."""
    col, row = np.round(r.world_to_pixel(np.asarray(xy, dtype=float))).astype(int)
    return img[row, col].astype(int)


@pytest.fixture
def renderer():
    r = Renderer("rgb_array", bounds=BOUNDS)
    yield r
    r.close()


def test_shape_dtype_default_and_custom_size():
    f = Frame(positions=np.zeros((3, 2)))
    r = Renderer("rgb_array")
    img = r.render(f)
    assert img.dtype == np.uint8 and img.shape == (600, 600, 3)
    r2 = Renderer("rgb_array", width=321, height=200)
    img2 = r2.render(f)
    assert img2.dtype == np.uint8 and img2.shape == (200, 321, 3)
    assert img2.flags.c_contiguous
    r.close()
    r2.close()


def test_fresh_array_each_call(renderer):
    f = Frame(positions=np.array([[0.0, 0.0], [3.0, 1.0]]), text="t = 0.00 s")
    a = renderer.render(f)
    b = renderer.render(f)
    assert a is not b and not np.shares_memory(a, b)
    np.testing.assert_array_equal(a, b)
    a[:] = 0  # writable and detached from the renderer
    c = renderer.render(f)
    np.testing.assert_array_equal(b, c)


def test_agents_have_their_colors(renderer):
    pos = np.array([[-6.0, -6.0], [6.0, -6.0], [0.0, 6.0], [-6.0, 5.0]])
    img = renderer.render(Frame(positions=pos, safety_radius=0.5))
    colors = agent_colors(len(pos)).astype(int)
    for i, p in enumerate(pos):
        np.testing.assert_array_equal(pixel(renderer, img, p), colors[i])
    assert len({tuple(c) for c in agent_colors(16)}) == 16
    assert len({tuple(c) for c in agent_colors(40)}) == 40


def test_y_axis_points_up_and_x_right(renderer):
    img = renderer.render(Frame(positions=np.array([[5.0, 5.0]]), safety_radius=0.5))
    col, row = renderer.world_to_pixel(np.array([5.0, 5.0]))
    assert row < 300 and col > 300  # upper right of the image
    assert tuple(img[150, 450]) == tuple(agent_colors(1)[0])


def test_x0_is_greenish_and_sets_drawn(renderer):
    outline = square(0.0, 0.0, 4.0)
    f = Frame(
        positions=np.array([[-8.0, -8.0], [8.0, 8.0]]),
        set_outlines=[square(-1.0, 0.0, 5.0), square(1.0, 0.0, 5.0)],
        x0_outline=outline,
    )
    img = renderer.render(f)
    r_, g, b = pixel(renderer, img, (0.0, 1.5))
    assert g > r_ + 20 and g > b + 20
    # left set's left side at x = -6 differs from the background
    assert tuple(pixel(renderer, img, (-6.0, 0.0))) != (255, 255, 255)


def test_edges_change_pixels_between_agents(renderer):
    pos = np.array([[-5.0, 0.0], [5.0, 0.0], [0.0, 7.0]])
    with_edge = renderer.render(Frame(positions=pos, edges=np.array([[0, 1]])))
    no_edge = renderer.render(Frame(positions=pos, edges=np.zeros((0, 2), dtype=int)))
    also_none = renderer.render(Frame(positions=pos, edges=[]))
    np.testing.assert_array_equal(no_edge, also_none)
    mid = pixel(renderer, with_edge, (0.0, 0.0))
    assert tuple(pixel(renderer, no_edge, (0.0, 0.0))) == (255, 255, 255)
    assert tuple(mid) != (255, 255, 255) and mid[0] == mid[1] == mid[2]  # grey
    assert np.any(with_edge != no_edge)


def test_collided_agents_red(renderer):
    pos = np.array([[-3.0, 0.0], [3.0, 0.0]])
    img = renderer.render(Frame(positions=pos, safety_radius=0.5, collided=np.array([True, False])))
    r_, g, b = pixel(renderer, img, pos[0])
    assert r_ > 200 and g < 60 and b < 60
    np.testing.assert_array_equal(pixel(renderer, img, pos[1]), agent_colors(2)[1])


def test_trails_and_sensing_and_text(renderer):
    n, T = 3, 20
    pos = np.array([[-5.0, 0.0], [0.0, 5.0], [5.0, 0.0]])
    trails = pos[None] + np.linspace(-3.0, 0.0, T)[:, None, None] * np.array([0.0, 1.0])
    trails[:5] = np.nan  # unfilled history
    base = renderer.render(Frame(positions=pos, safety_radius=0.3))
    img = renderer.render(
        Frame(
            positions=pos, safety_radius=0.3, sensing_radius=2.0, trails=trails, text="t = 3.20 s"
        )
    )
    assert tuple(pixel(renderer, img, (-5.0, -1.5))) != (255, 255, 255)  # trail below agent 0
    assert np.any(img[:30, :120] != base[:30, :120])  # text top-left
    assert img.shape == (600, 600, 3) and n == len(pos)


def test_auto_bounds_fit_and_expand():
    r = Renderer("rgb_array")
    f = Frame(positions=np.array([[0.0, 0.0], [2.0, 1.0]]), safety_radius=0.1)
    r.render(f)
    b0 = r.bounds
    assert b0[0] < 0.0 and b0[1] > 2.0 and b0[2] < 0.0 and b0[3] > 1.0
    r.render(f)
    assert r.bounds == b0  # fixed while agents stay inside
    far = Frame(positions=np.array([[0.0, 0.0], [20.0, 1.0]]), safety_radius=0.1)
    widths = []
    for _ in range(40):
        r.render(far)
        widths.append(r.bounds[1])
    assert widths[0] < widths[-1] and widths[-1] > 20.0  # grows, not in one jump
    assert widths[0] < 20.0
    # single agent: no zero-size view
    r2 = Renderer("rgb_array")
    assert r2.render(Frame(positions=np.zeros((1, 2)))).shape == (600, 600, 3)
    assert r2.bounds[1] > r2.bounds[0]


def test_bad_render_mode_and_frame_inputs():
    with pytest.raises(ValueError, match="render_mode"):
        Renderer("rgb")
    with pytest.raises(ValueError, match="bounds"):
        Renderer("rgb_array", bounds=(1.0, 0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="positions"):
        Frame(positions=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="edges"):
        Frame(positions=np.zeros((2, 2)), edges=np.array([[0, 2]]))
    with pytest.raises(ValueError, match="set_outlines"):
        Frame(positions=np.zeros((2, 2)), set_outlines=[square(0, 0, 1)])
    with pytest.raises(ValueError, match="collided"):
        Frame(positions=np.zeros((2, 2)), collided=np.array([1, 0]))


def test_human_mode_headless():
    r = Renderer("human", width=200, height=150, fps=1000)
    assert r.render(Frame(positions=np.array([[0.0, 0.0], [1.0, 1.0]]))) is None
    r.close()
    r.close()


def test_save_video_gif(tmp_path):
    r = Renderer("rgb_array", width=120, height=90, bounds=BOUNDS)
    frames = [r.render(Frame(positions=np.array([[-8.0 + 3.0 * k, 0.0]]))) for k in range(5)]
    path = tmp_path / "clip.gif"
    save_video(frames, str(path), fps=10)
    import imageio.v3 as iio

    back = iio.imread(path, index=None)
    assert back.shape[0] == 5 and back.shape[1:3] == (90, 120)
    with pytest.raises(ValueError, match="path"):
        save_video(frames, str(tmp_path / "clip.avi"))
    with pytest.raises(ValueError, match="frames"):
        save_video([], str(path))


@pytest.mark.skipif(importlib.util.find_spec("imageio_ffmpeg") is not None, reason="ffmpeg present")
def test_save_video_mp4_without_ffmpeg_suggests_gif(tmp_path):
    frames = [np.zeros((16, 16, 3), dtype=np.uint8)]
    with pytest.raises(ImportError, match=r"\.gif"):
        save_video(frames, str(tmp_path / "clip.mp4"))
