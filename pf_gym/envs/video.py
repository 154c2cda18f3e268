"""Videos of ``PoseFollowing-v0`` episodes that play in real time.

A control period is short (1–3 ms), so recording every step, as
``gymnasium.wrappers.RecordVideo`` does, gives a video many times slower than
the motion. :class:`RecordVideo` records every ``frame_skip``-th period
(default: the skip closest to ``fps`` frames per simulated second) and writes
the file at ``1 / (frame_skip · dt)`` frames per second, so one second of video
is one second of simulation. Files are written with imageio: ``.mp4`` needs
its ffmpeg plugin (``pip install 'pf_gym[video]'``), ``.gif`` needs only
pillow (a matplotlib dependency).
"""

from __future__ import annotations

import os
from pathlib import Path

import gymnasium as gym
import numpy as np

from pf_gym._validate import integer, positive_number

FORMATS = ("mp4", "gif")


def real_time_frame_skip(dt: float, fps: float) -> int:
    """The number of control periods per frame that comes closest to ``fps`` frames per simulated second."""
    return max(1, round(1.0 / (positive_number(fps, "fps") * positive_number(dt, "dt"))))


def write_video(path, frames, fps: float) -> Path:
    """Write ``frames`` (a list of ``(H, W, 3)`` uint8 arrays) to ``path`` (``.mp4`` or ``.gif``) at ``fps``."""
    import imageio.v2 as imageio

    path = Path(path)
    ext = path.suffix.lower().lstrip(".")
    if ext not in FORMATS:
        raise ValueError(f"video path must end in one of {['.' + f for f in FORMATS]}, got {str(path)!r}")
    if not frames:
        raise ValueError("no frames to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    if ext == "gif":
        imageio.mimsave(path, [np.asarray(f) for f in frames], duration=1000.0 / fps, loop=0)
        return path
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        raise ImportError("writing .mp4 needs imageio's ffmpeg plugin: pip install 'pf_gym[video]' (or write a .gif)") from None
    with imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=16, quality=7) as w:
        for f in frames:
            w.append_data(np.asarray(f))
    return path


class RecordVideo(gym.Wrapper):
    """Record episodes of an ``rgb_array`` env to video files that play in real time.

    Parameters
    ----------
    env : a ``PoseFollowing-v0`` env made with ``render_mode="rgb_array"`` (or any
        env whose ``unwrapped.dt`` is its control period).
    video_folder : where the files go (created if needed).
    episode_trigger : ``episode_id -> bool``, which episodes to record (default all).
    fps : frames per simulated second aimed at (default 30); ``frame_skip`` derives from it.
    frame_skip : control periods per frame (overrides ``fps``).
    name_prefix, video_format : the files are ``{name_prefix}-episode-{id}.{video_format}``.

    ``self.frame_skip`` and ``self.frames_per_sec`` (``1/(frame_skip·dt)``, the file's
    frame rate) are the values in use; ``self.paths`` lists the files written.
    """

    def __init__(
        self,
        env,
        video_folder,
        episode_trigger=None,
        fps: float = 30.0,
        frame_skip: int | None = None,
        name_prefix: str = "pf_gym",
        video_format: str = "mp4",
    ):
        super().__init__(env)
        if env.render_mode != "rgb_array":
            raise ValueError(f"RecordVideo needs an env made with render_mode='rgb_array', got render_mode={env.render_mode!r}")
        if video_format not in FORMATS:
            raise ValueError(f"video_format must be one of {list(FORMATS)}, got {video_format!r}")
        dt = getattr(env.unwrapped, "dt", None)
        if dt is None:
            raise ValueError("RecordVideo needs the env's control period as env.unwrapped.dt")
        self.frame_skip = real_time_frame_skip(dt, fps) if frame_skip is None else integer(frame_skip, "frame_skip", lo=1)
        self.frames_per_sec = 1.0 / (self.frame_skip * float(dt))
        self.video_folder = Path(os.fspath(video_folder))
        self.video_folder.mkdir(parents=True, exist_ok=True)
        self.episode_trigger = episode_trigger or (lambda episode_id: True)
        self.name_prefix = name_prefix
        self.video_format = video_format
        self.episode_id = -1
        self.paths: list[Path] = []
        self._frames: list = []
        self._recording = False
        self._step = 0

    def reset(self, **kwargs):
        self._finish()
        obs, info = self.env.reset(**kwargs)
        self.episode_id += 1
        self._recording = bool(self.episode_trigger(self.episode_id))
        self._step = 0
        if self._recording:
            self._frames = [self.env.render()]
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._step += 1
        if self._recording and (self._step % self.frame_skip == 0 or terminated or truncated):
            self._frames.append(self.env.render())
        if terminated or truncated:
            self._finish()
        return obs, reward, terminated, truncated, info

    def _finish(self) -> None:
        if self._recording and self._frames:
            name = f"{self.name_prefix}-episode-{self.episode_id}.{self.video_format}"
            self.paths.append(write_video(self.video_folder / name, self._frames, self.frames_per_sec))
        self._frames = []
        self._recording = False

    def close(self):
        self._finish()
        super().close()
