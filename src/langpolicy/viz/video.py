"""An episode film: each frame shows the attention over the candidates and the planned path."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from langpolicy.data.candidates import CandidateSlots
from langpolicy.expert.ik import IKSolver
from langpolicy.policy.model import ActOutput
from langpolicy.sim.camera import project
from langpolicy.sim.env import TabletopEnv


@dataclass
class SubtaskTrace:
    """What the policy did in one sub-task, for plots: (T, 7) arrays."""

    candidate_ids: list[str] = field(default_factory=list)
    attention: list[float] = field(default_factory=list)
    executed: list[np.ndarray] = field(default_factory=list)
    first_plan: np.ndarray | None = None  # (P, 7) the trajectory predicted at the first step
    phi: list[float] = field(default_factory=list)


class EpisodeFilm:
    """An Observer for `run_episode`: renders every `stride`-th step with overlays."""

    def __init__(
        self,
        texts: dict[str, str],
        stride: int = 2,
        on_frame: Callable[[np.ndarray], None] | None = None,
    ) -> None:
        """`on_frame` gets each frame (H, W, 3) uint8 as it is made (to stream the film)."""
        self.texts = texts
        self.stride = stride
        self.on_frame = on_frame
        self.frames: list[np.ndarray] = []
        self.traces: dict[str, SubtaskTrace] = {}
        self._ik: IKSolver | None = None
        self._count = 0

    def __call__(self, name: str, env: TabletopEnv, out: ActOutput, slots: CandidateSlots) -> None:
        assert env.world is not None
        trace = self.traces.setdefault(name, SubtaskTrace())
        if not trace.candidate_ids:
            trace.candidate_ids = [i for i, m in zip(slots.ids, slots.mask, strict=True) if m]
            trace.attention = [
                float(a) for a, m in zip(out.attention, slots.mask, strict=True) if m
            ]
            trace.first_plan = out.trajectory.copy()
        trace.executed.append(env.world.state)
        trace.phi.append(out.phi)
        self._count += 1
        if self._count % self.stride:
            return
        if self._ik is None:
            self._ik = IKSolver(env.world.model)
        self.frames.append(self._frame(name, env, out, slots))
        if self.on_frame is not None:
            self.on_frame(self.frames[-1])

    def _frame(
        self, name: str, env: TabletopEnv, out: ActOutput, slots: CandidateSlots
    ) -> np.ndarray:
        assert env.world is not None and self._ik is not None
        img = Image.fromarray(env.render())
        draw = ImageDraw.Draw(img)
        w, h = img.size
        for slot in range(len(slots.ids)):
            if not slots.mask[slot]:
                continue
            a = float(out.attention[slot])
            x0, y0, x1, y1 = (slots.features[slot, 1:] * [w, h, w, h]).tolist()
            shade = int(255 * a)
            draw.rectangle([x0, y0, x1, y1], outline=(255, 255 - shade, 0), width=1 + int(3 * a))
            draw.text((x0, max(0, y0 - 11)), f"{a:.2f}", fill=(255, 255 - shade, 0))
        tools = np.array([self._ik.forward(q[:6])[0] for q in out.trajectory])  # (P, 3)
        uv = project(env.world.model, tools)
        pts = [tuple(p) for p in uv.tolist()]
        if len(pts) > 1:
            draw.line(pts, fill=(0, 220, 255), width=2)
        draw.rectangle([0, 0, w, 14], fill=(0, 0, 0))
        draw.text(
            (3, 1), f"{name}: {self.texts.get(name, '')}   phi {out.phi:.2f}", fill=(255, 255, 255)
        )
        return np.asarray(img)

    def write(self, path: str | Path, fps: int = 10) -> None:
        """MP4 (H.264 via the ffmpeg that imageio-ffmpeg ships)."""
        import imageio.v2 as imageio

        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        with imageio.get_writer(
            str(p), fps=fps, codec="libx264", macro_block_size=1, ffmpeg_log_level="error"
        ) as writer:
            for frame in self.frames:
                # H.264 in yuv420p needs even sizes: 569 -> 570 by repeating the last column
                pad = ((0, frame.shape[0] % 2), (0, frame.shape[1] % 2), (0, 0))
                writer.append_data(np.pad(frame, pad, mode="edge"))  # type: ignore[attr-defined]
