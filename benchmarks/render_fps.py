"""Frames/s of ``setagg_env.rendering.render.Renderer`` in ``rgb_array`` mode on a synthetic scene.

python benchmarks/render_fps.py --frames 300 --agents 16 [--save /tmp/render_sample.png]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
try:
    from setagg_env.rendering.render import Frame, Renderer
except ImportError:  # run from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from setagg_env.rendering.render import Frame, Renderer


def circle(center: np.ndarray, radius: float, num: int = 128) -> np.ndarray:
    """Closed polyline ``(num, 2)`` of a circle."""
    th = np.linspace(0.0, 2.0 * np.pi, num, endpoint=False)
    return center + radius * np.stack([np.cos(th), np.sin(th)], axis=1)


def synthetic_frames(n: int, frames: int, trail: int, seed: int = 0) -> list[Frame]:
    """Agents spiralling from a ring towards the intersection of n disks (one shared)."""
    rng = np.random.default_rng(seed)
    ang = 2.0 * np.pi * np.arange(n) / n
    centers = 1.2 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    outlines = [circle(c, 2.0) for c in centers]
    if n >= 2:
        outlines[1] = outlines[0]  # a set shared by two agents is drawn once
    # X_0 approximated by the points of a fine grid inside every disk (convex hull outline).
    g = np.linspace(-2.0, 2.0, 161)
    xy = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    inside = np.all(np.linalg.norm(xy[:, None] - centers[None], axis=-1) <= 2.0, axis=1)
    pts = xy[inside] if inside.any() else np.zeros((1, 2))
    hull_ang = np.arctan2(pts[:, 1] - pts[:, 1].mean(), pts[:, 0] - pts[:, 0].mean())
    bins = np.linspace(-np.pi, np.pi, 65)
    idx = np.digitize(hull_ang, bins)
    rad = np.linalg.norm(pts - pts.mean(0), axis=1)
    x0 = np.array([pts[idx == b][np.argmax(rad[idx == b])] for b in np.unique(idx)])
    start = 5.0 * np.stack([np.cos(ang + 0.3), np.sin(ang + 0.3)], axis=1)
    steps = frames + trail
    t = np.arange(steps)[:, None, None] / max(steps - 1, 1)
    decay = np.exp(-3.0 * t)
    rot = (1.5 + rng.uniform(0.0, 1.5, n))[None, :, None] * t
    wobble = 0.15 * np.sin(20.0 * t + rng.uniform(0.0, 2.0 * np.pi, (1, n, 2)))
    path = (
        np.concatenate(
            [
                np.cos(rot) * start[None, :, :1] - np.sin(rot) * start[None, :, 1:],
                np.sin(rot) * start[None, :, :1] + np.cos(rot) * start[None, :, 1:],
            ],
            axis=2,
        )
        * decay
        + wobble * decay
    )
    out = []
    for k in range(trail, steps):
        q = path[k]
        d = np.linalg.norm(q[:, None] - q[None], axis=-1)
        i, j = np.nonzero(np.triu(d < 2.0, 1))
        out.append(
            Frame(
                positions=q,
                set_outlines=outlines,
                x0_outline=x0,
                edges=np.stack([i, j], axis=1),
                safety_radius=0.12,
                sensing_radius=0.6,
                trails=path[k - trail : k],
                text=f"t = {0.05 * k:.2f} s",
                collided=d[np.arange(n)].min(axis=1, initial=np.inf, where=~np.eye(n, dtype=bool))
                < 0.24,
            )
        )
    return out


def main(argv: list[str] | None = None) -> None:
    """Parse arguments, render, print frames/s."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--agents", type=int, default=16)
    ap.add_argument("--trail", type=int, default=50, help="trail length in steps")
    ap.add_argument("--width", type=int, default=600)
    ap.add_argument("--height", type=int, default=600)
    ap.add_argument("--save", type=str, default="", help="save a frame (one third in) as this .png")
    args = ap.parse_args(argv)
    frames = synthetic_frames(args.agents, args.frames, args.trail)
    r = Renderer("rgb_array", width=args.width, height=args.height)
    r.render(frames[0])  # warm-up (font, surface)
    keep = len(frames) // 3
    sample = None
    t0 = time.perf_counter()
    for k, f in enumerate(frames):
        img = r.render(f)  # not kept: a list of 1 MB arrays would measure page faults
        if k == keep:
            sample = img
    dt = time.perf_counter() - t0
    r.close()
    edges = int(np.mean([len(f.edges) for f in frames]))
    print(
        f"{len(frames) / dt:.1f} frames/s  ({1e3 * dt / len(frames):.2f} ms/frame; "
        f"{args.agents} agents, trail {args.trail}, ~{edges} edges, {args.width}x{args.height})"
    )
    if args.save:
        import imageio.v3 as iio

        iio.imwrite(args.save, sample)
        print(f"saved {args.save}")


if __name__ == "__main__":
    main()
