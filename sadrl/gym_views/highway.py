"""The simulator behind gymnasium: one sub-env (:class:`HighwayGymEnv`), the batch (:class:`HighwayVectorEnv`)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from torchrl.envs.utils import step_mdp

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.config import HighwayConfig
from sadrl.envs.highway import HighwayEnv
from sadrl.envs.metrics import Termination
from sadrl.gym_views.spaces import (RENDER_FPS, RENDER_MODES, action_space, check_render_mode,
                                    default_bank, observation_space, show)

__all__ = ["HighwayGymEnv", "HighwayVectorEnv"]


class _TorchBacked:
    """Shared plumbing: a HighwayEnv of batch ``B``, tensordict <-> numpy conversion, frames."""

    def _setup(self, bank, batch, config, device, seed, normalized, render_mode):
        self.render_mode = check_render_mode(render_mode)
        self.sim = HighwayEnv(default_bank(bank), batch_size=batch, config=config, device=device, seed=seed)
        self._normalized = normalized
        box = self.sim.action_spec.space
        self._low, self._high = box.low, box.high
        self._td = None
        self._view: dict = {}

    def _obs(self, td) -> dict[str, np.ndarray]:
        return {k: td["observation", k].cpu().numpy() for k in self.sim.observation_entries}

    def _action(self, action) -> torch.Tensor:
        a = torch.as_tensor(np.asarray(action, dtype=np.float32), device=self.sim.device)
        a = a.reshape(*self.sim.batch_size, 2)
        if self._normalized:  # [-1, 1] -> [low, high]
            a = self._low + 0.5 * (a + 1.0) * (self._high - self._low)
        return a

    def frame(self, index: int = 0) -> np.ndarray:
        """The ``(H, W, 3)`` uint8 picture of sub-env ``index``'s current state."""
        if self._td is None:
            raise RuntimeError(f"{type(self).__name__}.render called before reset")
        return self.sim.render(self._td, index)


class HighwayGymEnv(_TorchBacked, gym.Env):
    """One sub-env of :class:`~sadrl.envs.highway.HighwayEnv` behind the gymnasium API.

    Args:
        bank: scenarios (default: the train split of the embedded default set).
        config: environment settings.
        device: torch device of the simulation.
        seed: seed used until ``reset(seed=...)`` sets another.
        normalized_actions: actions in ``[-1, 1]^2`` mapped linearly onto the control bounds
            (as Stable-Baselines3 recommends); False takes ``[steering velocity [rad/s],
            acceleration [m/s^2]]`` directly.
        render_mode: ``"rgb_array"`` (``render()`` returns the frame), ``"human"`` (a window;
            needs a display) or None.

    ``info`` holds ``"termination"``, the reason's name (``"running"`` while it runs).
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": RENDER_FPS}

    def __init__(self, bank: ScenarioBank | None = None, config: HighwayConfig | None = None,
                 device: str | torch.device = "cpu", seed: int = 0, normalized_actions: bool = True,
                 render_mode: str | None = None):
        self._setup(bank, 1, config, device, seed, normalized_actions, render_mode)
        self.observation_space = observation_space(self.sim)
        self.action_space = action_space(self.sim, normalized_actions)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.sim.set_seed(seed)
        self._td = self.sim.reset()
        if self.render_mode == "human":
            self.render()
        return {k: v[0] for k, v in self._obs(self._td).items()}, {"termination": "running"}

    def step(self, action):
        if self._td is None:
            raise RuntimeError("HighwayGymEnv.step called before reset")
        self._td["action"] = self._action(action)
        out = self.sim.step(self._td)
        nxt = out["next"]
        self._td = step_mdp(out)
        if self.render_mode == "human":
            self.render()
        info = {"termination": Termination(int(nxt["termination"][0])).label}
        return ({k: v[0] for k, v in self._obs(nxt).items()}, float(nxt["reward"][0, 0]),
                bool(nxt["terminated"][0, 0]), bool(nxt["truncated"][0, 0]), info)

    def render(self) -> np.ndarray | None:
        """The current state's frame (``"rgb_array"``), or drawn in the window (``"human"``)."""
        if self.render_mode is None:
            return None
        frame = self.frame(0)
        if self.render_mode == "human":
            return show(frame, self._view)
        return frame


class HighwayVectorEnv(_TorchBacked, VectorEnv):
    """The whole batch of :class:`~sadrl.envs.highway.HighwayEnv` as a gymnasium ``VectorEnv``.

    Args:
        num_envs: number of sub-environments.
        bank, config, device, seed, normalized_actions, render_mode: as for :class:`HighwayGymEnv`.
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (or ``"NextStep"``): a finished sub-env
            returns its last observation and is reset by the next ``step``, which ignores its
            action and returns the new episode's first observation with reward 0;
            ``AutoresetMode.SAME_STEP``: it is reset in the step it ends, its last observation
            in ``infos["final_obs"]`` and its last info in ``infos["final_info"]``.

    ``infos["termination"]`` is an int array of :class:`~sadrl.envs.metrics.Termination`
    codes; ``render()`` returns the frames of all sub-envs (a tuple, gymnasium's convention),
    :meth:`frame` one of them.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": RENDER_FPS, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int, bank: ScenarioBank | None = None, config: HighwayConfig | None = None,
                 device: str | torch.device = "cpu", seed: int = 0, normalized_actions: bool = True,
                 render_mode: str | None = None, autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP):
        if render_mode == "human":
            raise ValueError("HighwayVectorEnv renders 'rgb_array' only; wrap it in gymnasium.wrappers.vector."
                             "HumanRendering to show the frames")
        self._setup(bank, num_envs, config, device, seed, normalized_actions, render_mode)
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        if self.autoreset_mode == AutoresetMode.DISABLED:
            raise ValueError("HighwayVectorEnv: autoreset_mode must be NEXT_STEP or SAME_STEP")
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self.num_envs = num_envs
        self.single_observation_space = observation_space(self.sim)
        self.single_action_space = action_space(self.sim, normalized_actions)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._pending = np.zeros(num_envs, dtype=bool)  # finished last step (NEXT_STEP resets them now)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.sim.set_seed(seed)
        self._td = self.sim.reset()
        self._pending[:] = False
        return self._obs(self._td), self._info(self._td)

    def _info(self, td) -> dict[str, np.ndarray]:
        return {"termination": td["termination"].cpu().numpy(), "_termination": np.ones(self.num_envs, bool)}

    def step(self, actions):
        if self._td is None:
            raise RuntimeError("HighwayVectorEnv.step called before reset")
        self._td["action"] = self._action(actions)
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            return self._step_same(self._td)
        return self._step_next(self._td)

    def _step_same(self, td):
        out, self._td = self.sim.step_and_maybe_reset(td)
        nxt = out["next"]
        done = nxt["done"][:, 0].cpu().numpy()
        infos = self._info(self._td)
        if done.any():
            last, last_info = self._obs(nxt), self._info(nxt)
            final = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                final[i] = {k: v[i] for k, v in last.items()}
            infos["final_obs"], infos["_final_obs"] = final, done.copy()
            last_info["_termination"] = done.copy()
            infos["final_info"], infos["_final_info"] = last_info, done.copy()
        return self._returns(self._obs(self._td), nxt, infos)

    def _step_next(self, td):
        nxt = self.sim.step(td)["next"]
        if self._pending.any():  # the sub-envs that ended last step start anew instead of stepping
            mask = torch.as_tensor(self._pending, device=self.sim.device)
            fresh = self.sim.reset(td.exclude("action").set("_reset", mask[:, None]))
            fresh["reward"] = torch.zeros_like(nxt["reward"])
            nxt[mask] = fresh.select(*nxt.keys(True, True))[mask]
        self._td = nxt.exclude("reward")
        self._pending = nxt["done"][:, 0].cpu().numpy()
        return self._returns(self._obs(nxt), nxt, self._info(nxt))

    def _returns(self, obs, nxt, infos):
        return (obs, nxt["reward"][:, 0].cpu().numpy(), nxt["terminated"][:, 0].cpu().numpy(),
                nxt["truncated"][:, 0].cpu().numpy(), infos)

    def render(self) -> tuple[np.ndarray, ...] | None:
        """The frames of all sub-envs' current states (``"rgb_array"``), or None."""
        if self.render_mode is None:
            return None
        return tuple(self.frame(i) for i in range(self.num_envs))
