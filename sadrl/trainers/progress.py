"""A training run's progress bar (tqdm: frames, elapsed, ETA, throughput, goal shares) and its throughput scalars."""

from __future__ import annotations

import collections
import time

from sadrl.io import STDOUT, progress_bar

__all__ = ["Progress"]


class Progress:
    """The bar over ``total`` frames from ``frames`` (a resumed run's) and the ``time/`` scalars.

    Args:
        total: the frames to train.
        frames: frames already trained.
        stream: where the bar goes (None: nowhere); on a terminal it redraws often, in a log
            once a minute and at the end (:func:`sadrl.io.progress_bar`).
    """

    def __init__(self, total: int, frames: int, stream=STDOUT):
        self.frames_start, self.t_start = frames, time.perf_counter()
        self.recent = collections.deque([(self.t_start, frames)], maxlen=11)
        self.test_goal = float("nan")
        self.bar = progress_bar(total, "training", stream, unit="frames", initial=frames, unit_scale=True)

    def rates(self, frames: int) -> dict[str, float]:
        """``time/frames_per_s`` since the start and ``time/frames_per_s_recent`` over the last 10 updates
        (without the compile warm-up), at ``frames``."""
        now = time.perf_counter()
        fps = (frames - self.frames_start) / max(now - self.t_start, 1e-9)
        self.recent.append((now, frames))
        (t0, f0), (t1, f1) = self.recent[0], self.recent[-1]
        return {"time/frames_per_s": fps, "time/frames_per_s_recent": (f1 - f0) / (t1 - t0) if t1 > t0 else fps}

    def show(self, values: dict) -> None:
        """Move the bar to ``values["frames"]``, with the training goal share and the last test's G."""
        self.test_goal = values.get("test/share/goal_reached", self.test_goal)
        self.bar.set_postfix_str(f"goal (train) {values.get('train/share_goal_reached', float('nan')):.1%}  "
                                 f"G (test) {self.test_goal:.1%}", refresh=False)
        self.bar.update(values["frames"] - self.bar.n)

    def close(self) -> None:
        self.bar.close()
