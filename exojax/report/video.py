"""The gait cycle as a video: 30 fps, time and gait-cycle percentage overlaid, muscles coloured by
activation and GRF arrows, written with imageio's ffmpeg plugin (imageio-ffmpeg ships the binary)."""
from __future__ import annotations

import warnings

import numpy as np

from exojax.errors import InputError
from exojax.report import render as rd
from exojax.report import scene as sc

FPS = 30
VIDEO_SIZE = (640, 480)


def video_indices(time, speed=0.25, fps=FPS):
    """Frame indices of a video of the cycle at ``speed`` x real time (nearest simulated frame)."""
    t = np.arange(time[0], time[-1] + 1e-12, speed / fps)
    return np.clip(np.searchsorted(time, t - 0.5 * (time[1] - time[0])), 0, len(time) - 1)


def overlay(img, lines):
    """Text (top left) and the muscle activation colour scale (bottom left) drawn on a frame."""
    from PIL import Image, ImageDraw, ImageFont
    im = Image.fromarray(img)
    draw = ImageDraw.Draw(im)
    h = im.height
    size = max(12, h // 30)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:            # Pillow < 10.1
        font = ImageFont.load_default()
    y = 6
    for line in lines:
        draw.text((8, y), line, fill=(20, 20, 20), font=font)
        y += size + 4
    w, bar_h, x0, y0 = im.width // 4, max(8, h // 40), 8, h - 2 * size - 12
    draw.rectangle((x0 - 4, y0 - 6, x0 + w + 14 + 9 * size, y0 + bar_h + size + 6), fill=(245, 245, 245))
    ramp = (255 * sc.muscle_rgb(np.linspace(0, 1, w))).astype(np.uint8)
    im.paste(Image.fromarray(np.repeat(ramp[None], bar_h, axis=0)), (x0, y0))
    draw.text((x0, y0 + bar_h + 2), "0", fill=(20, 20, 20), font=font)
    draw.text((x0 + w - size // 2, y0 + bar_h + 2), "1", fill=(20, 20, 20), font=font)
    draw.text((x0 + w + 8, y0 - 2), "muscle activation", fill=(20, 20, 20), font=font)
    return np.asarray(im)


def frame_images(S, frames, indices, size=VIDEO_SIZE, speed=0.25, progress=None, straps=False):
    """Rendered, annotated frames (a generator; the renderer is closed when it ends)."""
    S.show_exo(frames.exo_q is not None)
    r = rd.open_renderer(S.m, *size, **rd.VIDEO_QUALITY)
    try:
        for k in (progress(indices) if progress else indices):
            rd.pose(S, frames, k)
            img = rd.draw(r, S, rd.follow(S, distance=2.6, height=0.9), frames, k, straps=straps)
            head = f"{frames.case.upper()}   t = {frames.time[k]:.3f} s   gait cycle {frames.percent[k]:5.1f} %"
            yield overlay(img, [head, f"{speed:g}x speed; purple: GRF ({sc.GRF_M_PER_BW:.2f} m per body weight)"])
    finally:
        r.close()
        S.show_exo(True)


def require_writer(path):
    """InputError unless imageio and its ffmpeg plugin (the ``render`` extra) are installed."""
    try:
        import imageio.v2  # noqa: F401
        import imageio_ffmpeg
        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        raise InputError(path, "writing the video needs imageio and imageio-ffmpeg "
                               "(pip install 'exojax[render]'), or pass --no-video") from None


def write_video(path, S, frames, speed=0.25, size=VIDEO_SIZE, progress=None, gif=None, straps=False):
    """Write the cycle as MP4 (H.264) to ``path``; optionally a half-size GIF to ``gif``."""
    import imageio.v2 as imageio
    idx = video_indices(frames.time, speed)
    gif_frames = []
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="os.fork", category=RuntimeWarning)   # ffmpeg's Popen
        with imageio.get_writer(str(path), format="FFMPEG", fps=FPS, codec="libx264", quality=6,
                                pixelformat="yuv420p", macro_block_size=16, ffmpeg_log_level="error") as w:
            for img in frame_images(S, frames, idx, size, speed, progress=progress, straps=straps):
                w.append_data(img)
                if gif is not None:
                    gif_frames.append(img[::2, ::2])
    if gif is not None:
        imageio.mimsave(str(gif), gif_frames, format="GIF", duration=1000 / FPS, loop=0)
    return len(idx)
