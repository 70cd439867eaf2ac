"""Episodes as pictures: run a high-level policy on chosen scenarios and draw every step.

``sadrl watch POLICY --set DIR --scenario K -o episode.gif`` is :func:`watch`; the gymnasium
views' ``render()`` and the TorchRL env's ``render()`` draw with the same
:class:`~sadrl.envs.render.FrameRenderer`.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.config import HighwayConfig
from sadrl.envs.metrics import Termination
from sadrl.envs.render import FrameRenderer, FrameStyle, ego_pose
from sadrl.modules.options import LATERAL, LONGITUDINAL, NUM_OPTIONS, OPTIONS, OptionConfig
from sadrl.modules.shield import ShieldConfig

__all__ = ["EpisodeRecorder", "ego_pose", "option_text", "record_episodes", "tile"]


def option_text(option: int, mask: torch.Tensor | None, intervened: bool, interventions: int) -> str:
    """``"keep_lane/maintain | allowed K:1111 L:0011 R:1111 | shield 2"``: the running option, the mask by lateral part."""
    parts = [OPTIONS[int(option)]]
    if mask is not None:
        bits = "".join("1" if bool(m) else "0" for m in mask.reshape(NUM_OPTIONS))
        n = len(LONGITUDINAL)
        parts.append("allowed " + " ".join(f"{'KLR'[k]}:{bits[k * n:(k + 1) * n]}" for k in range(len(LATERAL))))
    parts.append(f"shield {interventions}" + (" (replaced)" if intervened else ""))
    return " | ".join(parts)


class EpisodeRecorder:
    """Draws the episodes of some rows of a batched run as it steps, from the first state to the last.

    Call it after every ``env.step`` with the env, the row index of each sub-env (a padded batch
    may repeat a row: its first sub-env is drawn), the step's index within the episode and the
    tensordict the step returned; every ``every``-th step is drawn, and the last.

    Args:
        bank: the scenarios.
        rows: for each row to draw, its scenario (an index into ``bank``).
    """

    def __init__(self, bank: ScenarioBank, rows: dict[int, int], style: FrameStyle | None = None, every: int = 1):
        self.every = every
        self.renderers = {r: FrameRenderer(bank, k, style) for r, k in rows.items()}
        self.frames: dict[int, list[np.ndarray]] = {r: [] for r in rows}
        self.ended = dict.fromkeys(rows, "")
        self._where: dict[int, int] = {}

    @property
    def done(self) -> bool:
        return all(self.ended.values())

    def __call__(self, env, rows: torch.Tensor, step: int, td) -> None:
        if step == 0:  # a new batch: where the recorded rows are in it
            self._where = {}
            for i, r in enumerate(rows.tolist()):
                if r in self.renderers and not self.ended[r]:
                    self._where.setdefault(r, i)
        base, nxt = getattr(env, "base_env", env), td["next"]
        config, mask = base.config, td.get("action_mask", None)
        for r, i in self._where.items():
            drawn, ends = step % self.every == 0, bool(nxt["done"][i])
            if self.ended[r] or not (drawn or ends):
                continue
            text = option_text(nxt["executed_option"][i], None if mask is None else mask[i],
                               bool(nxt["shield_intervened"][i]), int(nxt["shield_interventions"][i]))
            draw = self.renderers[r].frame
            if drawn:
                self.frames[r].append(draw(int(td["state", "t"][i]), ego_pose(td["state"], i, config), text,
                                           base.moved_vehicles(td["state"], i)))
            if ends:
                self.ended[r] = Termination(int(nxt["termination"][i])).label
                self.frames[r].append(draw(int(nxt["state", "t"][i]), ego_pose(nxt["state"], i, config),
                                           f"{text} | {self.ended[r].upper()}", base.moved_vehicles(nxt["state"], i)))


@torch.no_grad()
def record_episodes(policy: TensorDictModuleBase, bank: ScenarioBank, scenarios: list[int], *,
                    config: HighwayConfig | None = None, options: OptionConfig | None = None,
                    shield: ShieldConfig | None = None, device: torch.device | str | None = None,
                    deterministic: bool = True, style: FrameStyle | None = None,
                    every: int = 1) -> tuple[list[list[np.ndarray]], list[str]]:
    """Play ``policy`` once on each of ``scenarios`` (in one batch); every step drawn (with ``every=k``
    every k-th step, from the first, and the last: fewer pictures, smaller files).

    Returns:
        The frames of each episode (its first state to its last, inclusive) and how each ended.
    """
    from sadrl.evaluate import observing
    from sadrl.modules.hierarchy import hierarchical_policy, make_env

    config = observing(config or HighwayConfig(), [policy])
    B = len(scenarios)
    env, pilot = make_env(bank, batch_size=B, config=config, device=device, options=options, shield=shield)
    run = hierarchical_policy(policy, pilot)
    base = getattr(env, "base_env", env)
    base.fix_scenarios(torch.as_tensor(scenarios, dtype=torch.long, device=env.device))
    recorder = EpisodeRecorder(bank, dict(enumerate(scenarios)), style, every)
    rows = torch.arange(B)
    mode = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    with set_exploration_type(mode):
        td = env.reset()
        for step in range(int(bank.horizon.max()) + 1):
            td = env.step(run(td))
            recorder(env, rows, step, td)
            if recorder.done:
                break
            td = step_mdp(td, keep_other=True)
    base.fix_scenarios(None)
    return [recorder.frames[i] for i in range(B)], [recorder.ended[i] or "running" for i in range(B)]


def tile(episodes: list[list[np.ndarray]], columns: int | None = None) -> list[np.ndarray]:
    """Frames of several episodes side by side in a grid; an episode that ended keeps its last frame."""
    n = len(episodes)
    columns = columns or (1 if n < 4 else 2)
    rows = math.ceil(n / columns)
    h, w, _ = episodes[0][0].shape
    length = max(len(e) for e in episodes)
    out = []
    for t in range(length):
        canvas = np.full((rows * h, columns * w, 3), 255, dtype=np.uint8)
        for k, ep in enumerate(episodes):
            r, c = divmod(k, columns)
            canvas[r * h:(r + 1) * h, c * w:(c + 1) * w] = ep[min(t, len(ep) - 1)]
        out.append(canvas)
    return out

