"""The hierarchical environment's whole batch behind gymnasium: :class:`HighwayOptionsVectorEnv`."""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from torchrl.envs.utils import step_mdp

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.config import HighwayConfig
from sadrl.gym_views.spaces import RENDER_FPS, default_bank, observation_space
from sadrl.modules.decisions import DecisionRule
from sadrl.modules.hierarchy import make_env
from sadrl.modules.options import NUM_OPTIONS, OptionConfig
from sadrl.modules.shield import ShieldConfig
from sadrl.watch import option_text

__all__ = ["HighwayOptionsVectorEnv"]


class HighwayOptionsVectorEnv(VectorEnv):
    """``num_envs`` sub-envs of the hierarchical environment in one batched simulator.

    One ``step`` is one decision of every sub-env, as in
    :class:`~sadrl.gym_views.options.HighwayOptionsGymEnv`: the batch steps at 0.1 s until each
    sub-env's option has run to its next decision (or its episode ended); a sub-env that is
    through waits, its state unchanged, for the others. Sub-env ``i`` behaves exactly like a
    single view seeded ``seed + i``.

    Args:
        num_envs: number of sub-environments.
        bank, config, device, seed, options, shield: as for the single view.
        render_mode: ``"rgb_array"`` (``render()``: every sub-env's frame) or None.
        autoreset_mode: ``NEXT_STEP`` or ``SAME_STEP``, as for
            :class:`~sadrl.gym_views.highway.HighwayVectorEnv`.

    ``infos`` holds ``"termination"`` (int :class:`~sadrl.envs.metrics.Termination` codes),
    ``"action_mask"``, and for the sub-envs that decided ``"shield_intervened"``,
    ``"executed_option"`` and ``"steps"`` (with gymnasium's ``"_key"`` masks).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": RENDER_FPS, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int, bank: ScenarioBank | None = None, config: HighwayConfig | None = None,
                 device: str | torch.device = "cpu", seed: int = 0, options: OptionConfig | None = None,
                 shield: ShieldConfig | None = None, render_mode: str | None = None,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"HighwayOptionsVectorEnv renders 'rgb_array' only, got {render_mode!r}")
        self.render_mode = render_mode
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        if self.autoreset_mode == AutoresetMode.DISABLED:
            raise ValueError("HighwayOptionsVectorEnv: autoreset_mode must be NEXT_STEP or SAME_STEP")
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self.env, self.pilot = make_env(default_bank(bank), num_envs, config, device, seed, options, shield)
        self.rule = DecisionRule(self.pilot.options.decision_period, self.pilot.dt,
                                 on_lane_open=self.pilot.options.decide_when_lane_opens)
        self.num_envs = num_envs
        base = observation_space(self.env.base_env)
        self.single_observation_space = spaces.Dict({**base.spaces, "action_mask": spaces.MultiBinary(NUM_OPTIONS)})
        self.single_action_space = spaces.Discrete(NUM_OPTIONS)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._td = None
        self._shown = None  # the last step's executed options, interventions, which sub-envs decided
        self._pending = torch.zeros(num_envs, dtype=torch.bool, device=self.env.device)

    def _obs(self, td) -> dict[str, np.ndarray]:
        out = {k: td["observation", k].cpu().numpy() for k in self.env.base_env.observation_entries}
        out["action_mask"] = td["action_mask"].cpu().numpy().astype(np.int8)
        return out

    def _info(self, td, rows: torch.Tensor) -> dict[str, np.ndarray]:
        """``termination`` and ``action_mask`` of every sub-env of ``td``, for the sub-envs in ``rows``."""
        mask = rows.cpu().numpy()
        return {"termination": td["termination"].cpu().numpy(), "_termination": mask,
                "action_mask": td["action_mask"].cpu().numpy(), "_action_mask": mask.copy()}

    def _reset_rows(self, td, rows: torch.Tensor):
        """``td`` with the sub-envs in ``rows`` (bool ``(B,)``) started anew."""
        fresh = self.env.reset(td.exclude("action").set("_reset", rows[:, None]))
        td = td.clone()
        for key in td.keys(True, True):
            if key in fresh.keys(True, True):
                td[key][rows] = fresh[key][rows]
        return td

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.env.set_seed(seed)
        self._td = self.env.reset()
        self._pending.zero_()
        self._shown = None
        every = torch.ones(self.num_envs, dtype=torch.bool)
        return self._obs(self._td), self._info(self._td, every)

    def step(self, actions):
        if self._td is None:
            raise RuntimeError("HighwayOptionsVectorEnv.step called before reset")
        option = torch.as_tensor(np.asarray(actions), dtype=torch.long, device=self.env.device).reshape(self.num_envs)
        if ((option < 0) | (option >= NUM_OPTIONS)).any():
            raise ValueError(f"HighwayOptionsVectorEnv.step: options {option.tolist()} outside [0, {NUM_OPTIONS})")
        td, fresh = self._td, self._pending.clone()
        if fresh.any():  # NEXT_STEP: the sub-envs that ended last step start anew instead of deciding
            td = self._reset_rows(td, fresh)
        active = ~fresh
        reward = torch.zeros(self.num_envs, device=self.env.device)
        steps = torch.zeros(self.num_envs, dtype=torch.long, device=self.env.device)
        intervened = torch.zeros(self.num_envs, dtype=torch.bool, device=self.env.device)
        last = None  # each sub-env's last step's output
        while active.any():
            td["option"] = option
            nxt_full = self.env.step(self.pilot(self.rule(td)))
            nxt = nxt_full["next"]
            reward += torch.where(active, nxt["reward"][:, 0], 0.0)
            steps += active.long()
            intervened |= active & nxt["shield_intervened"]
            last = nxt.clone() if last is None else last
            for key in last.keys(True, True):
                last[key][active] = nxt[key][active]
            after = step_mdp(nxt_full, keep_other=True)
            for key in after.keys(True, True):  # the sub-envs through with their decision wait
                if key in td.keys(True, True):
                    after[key][~active] = td[key][~active]
            td = after
            probe = td.select(*(k for k in self.rule.in_keys if k in td.keys(True))).clone()
            probe["option"] = option
            active = active & ~nxt["done"][:, 0] & ~self.rule(probe)["decision"]
        self._td = td
        decided = (~fresh).cpu().numpy()
        if last is None:
            last = td
        info = self._info(td, torch.ones(self.num_envs, dtype=torch.bool))
        info["termination"] = np.where(decided, last["termination"].cpu().numpy(), 0)
        for key, value in (("shield_intervened", intervened), ("executed_option", last.get("executed_option", option)),
                           ("steps", steps)):
            info[key], info[f"_{key}"] = value.cpu().numpy(), decided.copy()
        done = torch.where(fresh, False, last["done"][:, 0])
        terminated = torch.where(fresh, False, last["terminated"][:, 0]).cpu().numpy()
        truncated = torch.where(fresh, False, last["truncated"][:, 0]).cpu().numpy()
        obs = self._obs(td)
        self._shown = (info["executed_option"], intervened.cpu().numpy(), decided)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._pending = done.clone()
        elif done.any():
            d = done.cpu().numpy()
            final = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(d):
                final[i] = {k: v[i] for k, v in obs.items()}
            final_info = {k: v.copy() for k, v in info.items()}
            for key in [k for k in final_info if k.startswith("_")]:
                final_info[key] = final_info[key] & d
            self._td = td = self._reset_rows(td, done)
            obs = self._obs(td)
            info.update(self._info(td, torch.ones(self.num_envs, dtype=torch.bool)))
            info["termination"][d] = 0
            for key in ("shield_intervened", "executed_option", "steps"):
                info[f"_{key}"] = info[f"_{key}"] & ~d
            info["final_obs"], info["_final_obs"] = final, d.copy()
            info["final_info"], info["_final_info"] = final_info, d.copy()
            self._shown[2][d] = False
        return obs, reward.cpu().numpy(), terminated, truncated, info

    def render(self) -> tuple[np.ndarray, ...] | None:
        """The frames of all sub-envs' current states (``"rgb_array"``), or None."""
        if self.render_mode is None:
            return None
        if self._td is None:
            raise RuntimeError("HighwayOptionsVectorEnv.render called before reset")
        frames = []
        for i in range(self.num_envs):
            text = ""
            if self._shown is not None and self._shown[2][i]:
                text = option_text(self._shown[0][i], self._td["action_mask"][i], bool(self._shown[1][i]),
                                   int(self._td["shield_interventions"][i]))
            frames.append(self.env.base_env.render(self._td, i, text))
        return tuple(frames)
