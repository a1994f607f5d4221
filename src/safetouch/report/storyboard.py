"""Rendered pictures of a run: a storyboard like the paper's fig. 8 and an animated GIF."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from safetouch.report.render import FrameRenderer
from safetouch.report.style import modes
from safetouch.sim.recording import Recording
from safetouch.sim.world import GRASP_DISTANCE


def font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):  # pragma: no cover - Pillow without FreeType
        return ImageFont.load_default()


TOUCH_FORCE_N = 1.0
"""A cuff force this large (N) counts as the person's touch in :func:`story_events`."""
REACH_START_M = 0.01
"""The reach is under way once the hand is this far (m) from where it started."""
STORY = ("reaching", "touch", "elbow lifted", "grasped")
"""What the panels of an event-keyed storyboard show (paper fig. 8, [A]–[D])."""


def story_events(rec: Recording) -> list[int] | None:
    """The cycles of the paper's fig. 8 events, or None if the run does not show them in
    that order: [A] the reach under way (halfway between the hand starting to move,
    ``REACH_START_M``, and the touch), [B] the touch begins (a cuff force ≥
    ``TOUCH_FORCE_N``), [C] the elbow lifted (the largest excursion of α from its value
    at the touch, up to the touch's end), [D] the hand at the object and the gripper
    closed (the last cycle, if the hand came within ``GRASP_DISTANCE`` of the target).
    """
    n = len(rec.t)
    if rec.target is None or n < 4:
        return None
    force = np.nan_to_num(np.asarray(rec.skin_force, float).reshape(n, -1))
    touched = np.flatnonzero(force.max(axis=1, initial=0.0) >= TOUCH_FORCE_N)
    moved = np.flatnonzero(np.linalg.norm(rec.hand - rec.hand[0], axis=1) > REACH_START_M)
    near = np.linalg.norm(rec.hand - np.asarray(rec.target, float), axis=1) <= GRASP_DISTANCE
    if not (touched.size and moved.size and near.any()):
        return None
    i_r, i_b, i_e = int(moved[0]), int(touched[0]), int(touched[-1])
    alpha = np.asarray(rec.arm_angle, float)
    i_c = i_b + int(np.argmax(np.abs(alpha[i_b : i_e + 1] - alpha[i_b])))
    picks = [(i_r + i_b) // 2, i_b, i_c, n - 1]
    ordered = i_r < i_b and all(a < b for a, b in itertools.pairwise(picks))
    return picks if ordered and not near[: i_c + 1].any() else None


def _snapshot_indices(rec: Recording, frames: int) -> list[int]:
    n = len(rec.t)
    snaps = [int(i) for i in rec.snapshots if 0 <= int(i) < n]
    if snaps:
        return sorted(dict.fromkeys(snaps))
    return [int(i) for i in np.unique(np.linspace(0, n - 1, max(frames, 1)).round())]


def _caption(rec: Recording, i: int, event: str | None = None) -> str:
    parts = [f"t = {rec.t[i]:.2f} s", event or str(modes(rec)[i])]
    force = np.asarray(rec.skin_force, float).reshape(len(rec.t), -1)
    if force.shape[1] and np.isfinite(force[i]).any() and float(np.nanmax(force[i])) >= 0.5:
        c = int(np.nanargmax(force[i]))
        parts.append(f"{force[i, c]:.0f} N on {rec.cuff_names[c]}")
    return "  ·  ".join(parts)


_PAD, _HEADER, _CAPTION, _FOOTER = 10, 40, 26, 24


def storyboard_layout(
    n: int, size: tuple[int, int]
) -> tuple[tuple[int, int], list[tuple[int, int, int, int]]]:
    """Geometry of a storyboard of ``n`` panels of ``size`` = (width, height) px: up to four
    panels a row, a title above, a caption under each panel, a legend at the bottom.

    Returns:
        (sheet width, sheet height) and each panel's box (left, top, right, bottom) (px).
    """
    w, h = size
    cols = max(1, min(n, 4))
    rows = max(1, math.ceil(n / cols))
    boxes = []
    for k in range(n):
        r, c = divmod(k, cols)
        x = _PAD + c * (w + _PAD)
        y = _HEADER + r * (h + _CAPTION + _PAD)
        boxes.append((x, y, x + w, y + h))
    sheet = (cols * w + (cols + 1) * _PAD, _HEADER + rows * (h + _CAPTION + _PAD) + _FOOTER)
    return sheet, boxes


def write_storyboard(
    rec: Recording,
    out_path: str | Path,
    frames: int = 4,
    size: tuple[int, int] = (480, 360),
) -> Path:
    """Rendered frames of the run side by side, labelled [A], [B], … (paper fig. 8).

    The frames are keyed to the events of the paper's fig. 8 when the run shows them in
    its order (:func:`story_events`: [A] reach under way, [B] touch, [C] elbow lifted,
    [D] reached and grasped; the caption names the event); otherwise the recording's
    ``snapshots`` if it has any, else ``frames`` evenly spaced cycles. Each panel shows
    the world at that cycle (obstacles blue = known, red = unseen; green dot = target;
    dark line = the hand's path so far) with its letter, and a caption with the time, the
    event or the controller mode, and the largest skin force. Up to four panels per row
    (see :func:`storyboard_layout`).

    Args:
        rec: the run (needs ``mjcf``; ``qpos``/``mocap`` when the world has free or mocap
            bodies, else the joints are set from ``q``).
        out_path: PNG to write.
        frames: number of panels when the recording has no snapshots.
        size: (width, height) of one panel (px).

    Returns:
        ``out_path``.

    Raises:
        RenderError: no offscreen OpenGL, or the world does not load.
    """
    w, h = size
    events = story_events(rec)
    idx = events or _snapshot_indices(rec, frames)
    names = STORY if events else (None,) * len(idx)
    with FrameRenderer(rec, w, h) as fr:
        images = [fr.render(i) for i in idx]
    (W, H), boxes = storyboard_layout(len(idx), size)
    sheet = Image.new("RGB", (W, H), "white")
    draw = ImageDraw.Draw(sheet)
    draw.text((_PAD, 10), f"{rec.scenario}: storyboard", fill="black", font=font(20))
    big, small = font(26), font(14)
    for k, (i, img, (x, y, _, _), name) in enumerate(zip(idx, images, boxes, names, strict=True)):
        sheet.paste(Image.fromarray(img), (x, y))
        letter = f"[{chr(ord('A') + k)}]" if k < 26 else f"[{k + 1}]"
        draw.rectangle((x, y, x + 54, y + 36), fill=(255, 255, 255))
        draw.text((x + 6, y + 3), letter, fill="black", font=big)
        draw.text((x + 2, y + h + 5), _caption(rec, i, name), fill=(40, 40, 40), font=small)
    legend = (
        "blue: obstacle known to the controller   red: unseen obstacle   "
        "green: target   dark line: hand path so far"
    )
    draw.text((_PAD, H - 20), legend, fill=(90, 90, 90), font=font(13))
    path = Path(out_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(path)
    return path


def animation_indices(rec: Recording, fps: float, max_frames: int) -> list[int]:
    """Cycles shown by :func:`write_animation`.

    One frame per ``1/fps`` of simulated time (real-time playback), thinned evenly to at
    most ``max_frames`` (then the GIF plays faster than real time).
    """
    n = len(rec.t)
    want = max(1, math.ceil(rec.duration_s * fps))
    count = max(1, min(n, want, max_frames))
    return [int(i) for i in np.unique(np.linspace(0, n - 1, count).round())]


def write_animation(
    rec: Recording,
    out_path: str | Path,
    fps: int = 20,
    size: tuple[int, int] = (320, 240),
    max_frames: int = 200,
) -> Path:
    """An animated GIF of the run, each frame stamped with its time (and the speed-up when
    the run had to be thinned to ``max_frames``).

    Args:
        rec: the run (see :func:`write_storyboard`).
        out_path: GIF to write.
        fps: frames per second of playback.
        size: (width, height) of a frame (px).
        max_frames: upper bound on the number of frames.

    Returns:
        ``out_path``.

    Raises:
        RenderError: no offscreen OpenGL, or the world does not load.
    """
    w, h = size
    idx = animation_indices(rec, fps, max_frames)
    speed = rec.duration_s / (len(idx) / fps) if idx else 1.0
    stamp_font = font(max(10, h // 20))
    frames = []
    with FrameRenderer(rec, w, h, shadows=False) as fr:
        for i in idx:
            im = Image.fromarray(fr.render(i))
            draw = ImageDraw.Draw(im)
            stamp = f"{rec.scenario}  t = {rec.t[i]:.2f} s  {modes(rec)[i]}"
            if speed > 1.05:
                stamp += f"  ({speed:.1f}× speed)"
            box = draw.textbbox((6, 5), stamp, font=stamp_font)
            draw.rectangle((box[0] - 3, box[1] - 2, box[2] + 3, box[3] + 2), fill=(25, 25, 30))
            draw.text((6, 5), stamp, fill=(255, 255, 255), font=stamp_font)
            frames.append(im.quantize(colors=255, method=Image.Quantize.MEDIANCUT))
    path = Path(out_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(
        path,
        save_all=True,
        append_images=frames[1:],
        duration=round(1000 / fps),
        loop=0,
        optimize=False,
        disposal=1,
    )
    return path


__all__ = [
    "animation_indices",
    "story_events",
    "storyboard_layout",
    "write_animation",
    "write_storyboard",
]
