"""The hierarchical environment behind gymnasium: one sub-env whose action is an option index."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from torchrl.envs.utils import step_mdp

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.config import HighwayConfig
from sadrl.envs.metrics import Termination
from sadrl.gym_views.spaces import (RENDER_FPS, RENDER_MODES, check_render_mode, default_bank,
                                    observation_space, show)
from sadrl.modules.decisions import DecisionRule
from sadrl.modules.hierarchy import make_env
from sadrl.modules.options import NUM_OPTIONS, OptionConfig
from sadrl.modules.shield import ShieldConfig
from sadrl.watch import option_text

__all__ = ["HighwayOptionsGymEnv"]


class HighwayOptionsGymEnv(gym.Env):
    """One sub-env of the hierarchical environment behind the gymnasium API.

    Args:
        bank: scenarios (default: the train split of the embedded default set).
        config: environment settings.
        device: torch device of the simulation.
        seed: seed used until ``reset(seed=...)`` sets another.
        options: what the options mean.
        shield: the shield's thresholds (``ShieldConfig(enabled=False)``: no shield).
        render_mode: ``"rgb_array"``, ``"human"`` (needs a display) or None; the frame's text
            line names the option the pilot executed, the shield's mask and interventions.

    ``info`` holds ``"termination"`` (the reason's name), ``"action_mask"`` (bool, 12),
    ``"shield_intervened"`` (at any of the steps), ``"executed_option"`` (what the pilot executed
    last) and ``"steps"`` (simulator steps the option ran).
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": RENDER_FPS}

    def __init__(self, bank: ScenarioBank | None = None, config: HighwayConfig | None = None,
                 device: str | torch.device = "cpu", seed: int = 0, options: OptionConfig | None = None,
                 shield: ShieldConfig | None = None, render_mode: str | None = None):
        self.render_mode = check_render_mode(render_mode)
        self.env, self.pilot = make_env(default_bank(bank), 1, config, device, seed, options, shield)
        self.rule = DecisionRule(self.pilot.options.decision_period, self.pilot.dt,
                                 on_lane_open=self.pilot.options.decide_when_lane_opens)
        base = observation_space(self.env.base_env)
        self.observation_space = spaces.Dict({**base.spaces, "action_mask": spaces.MultiBinary(NUM_OPTIONS)})
        self.action_space = spaces.Discrete(NUM_OPTIONS)
        self._td = None
        self._shown: tuple[int, bool] | None = None  # the last step's executed option and intervention
        self._view: dict = {}

    def _obs(self, td) -> dict[str, np.ndarray]:
        out = {k: td["observation", k][0].cpu().numpy() for k in self.env.base_env.observation_entries}
        out["action_mask"] = td["action_mask"][0].cpu().numpy().astype(np.int8)
        return out

    def action_masks(self) -> np.ndarray:
        """The options the shield allows now, ``(12,)`` bool."""
        if self._td is None:
            raise RuntimeError("HighwayOptionsGymEnv.action_masks called before reset")
        return self._td["action_mask"][0].cpu().numpy()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.env.set_seed(seed)
        self._td = self.env.reset()
        self._shown = None
        if self.render_mode == "human":
            self.render()
        return self._obs(self._td), {"termination": "running", "action_mask": self.action_masks()}

    def step(self, action):
        if self._td is None:
            raise RuntimeError("HighwayOptionsGymEnv.step called before reset")
        option = int(np.asarray(action).reshape(()))
        if not 0 <= option < NUM_OPTIONS:
            raise ValueError(f"HighwayOptionsGymEnv.step: option {option} outside [0, {NUM_OPTIONS})")
        proposal = torch.tensor([option], device=self.env.device)
        reward, steps, intervened = 0.0, 0, False
        while True:  # the option runs until the next decision or the end of the episode
            self._td["option"] = proposal
            out = self.env.step(self.pilot(self.rule(self._td)))
            nxt = out["next"]
            reward, steps = reward + float(nxt["reward"][0, 0]), steps + 1
            intervened = intervened or bool(nxt["shield_intervened"][0])
            self._td = step_mdp(out, keep_other=True)
            if bool(nxt["done"][0, 0]) or self._decides_next(proposal):
                break
        self._shown = (int(nxt["executed_option"][0]), intervened)
        if self.render_mode == "human":
            self.render()
        info = {"termination": Termination(int(nxt["termination"][0])).label, "action_mask": self.action_masks(),
                "shield_intervened": intervened, "executed_option": int(nxt["executed_option"][0]), "steps": steps}
        return (self._obs(nxt), reward, bool(nxt["terminated"][0, 0]), bool(nxt["truncated"][0, 0]), info)

    def render(self) -> np.ndarray | None:
        """The current state's frame (``"rgb_array"``), or drawn in the window (``"human"``)."""
        if self.render_mode is None:
            return None
        if self._td is None:
            raise RuntimeError("HighwayOptionsGymEnv.render called before reset")
        text = ""
        if self._shown is not None:
            count = self._td.get("shield_interventions", None)
            text = option_text(self._shown[0], self._td["action_mask"][0], self._shown[1],
                               0 if count is None else int(count[0]))
        frame = self.env.base_env.render(self._td, 0, text)
        return show(frame, self._view) if self.render_mode == "human" else frame

    def _decides_next(self, proposal: torch.Tensor) -> bool:
        """Whether the decision rule would choose anew at the current state."""
        probe = self._td.select(*(k for k in self.rule.in_keys if k in self._td.keys(True))).clone()
        probe["option"] = proposal
        return bool(self.rule(probe)["decision"][0])

