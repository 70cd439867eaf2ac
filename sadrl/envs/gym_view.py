"""Gymnasium views of the simulator: one sub-env as a ``gymnasium.Env``, the batch as a ``VectorEnv``.

``gymnasium.make("sadrl/Highway-v0")`` gives the single-env view (what Stable-Baselines3
wraps); :class:`HighwayVectorEnv` steps the whole batch at once and resets finished
sub-envs in the same step (``AutoresetMode.SAME_STEP``: the returned observation is the new
episode's first, the last one is in ``info["final_obs"]``).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from torchrl.envs.utils import step_mdp

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.config import HighwayConfig
from sadrl.envs.highway import HighwayEnv
from sadrl.envs.metrics import Termination

__all__ = ["HighwayGymEnv", "HighwayVectorEnv", "GYM_ID", "observation_space"]

GYM_ID = "sadrl/Highway-v0"
_OBS_KEYS = ("ego", "neighbors", "goal")


def observation_space(env: HighwayEnv) -> spaces.Dict:
    """The Dict observation space of one sub-env of ``env``."""
    spec = env.observation_spec["observation"]
    return spaces.Dict({
        k: spaces.Box(-np.inf, np.inf, shape=tuple(spec[k].shape[1:]), dtype=np.float32) for k in _OBS_KEYS
    })


def _action_space(env: HighwayEnv, normalized: bool) -> spaces.Box:
    if normalized:
        return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
    box = env.action_spec.space
    return spaces.Box(box.low[0].cpu().numpy(), box.high[0].cpu().numpy(), dtype=np.float32)


def _default_bank() -> ScenarioBank:
    from sadrl.envs.builders import random_traffic_bank

    return random_traffic_bank(32, seed=0)


class _TorchBacked:
    """Shared plumbing: a HighwayEnv of batch ``B`` and tensordict <-> numpy conversion."""

    def _setup(self, bank, batch, config, device, seed, normalized):
        self.sim = HighwayEnv(bank if bank is not None else _default_bank(), batch_size=batch, config=config,
                              device=device, seed=seed)
        self._normalized = normalized
        box = self.sim.action_spec.space
        self._low, self._high = box.low, box.high
        self._td = None

    def _obs(self, td) -> dict[str, np.ndarray]:
        return {k: td["observation", k].cpu().numpy() for k in _OBS_KEYS}

    def _action(self, action) -> torch.Tensor:
        a = torch.as_tensor(np.asarray(action, dtype=np.float32), device=self.sim.device)
        a = a.reshape(*self.sim.batch_size, 2)
        if self._normalized:  # [-1, 1] -> [low, high]
            a = self._low + 0.5 * (a + 1.0) * (self._high - self._low)
        return a


class HighwayGymEnv(_TorchBacked, gym.Env):
    """One sub-env of :class:`~sadrl.envs.highway.HighwayEnv` behind the gymnasium API.

    Args:
        bank: scenarios (default: a small random-traffic bank).
        config: environment settings.
        device: torch device of the simulation.
        seed: seed used until ``reset(seed=...)`` sets another.
        normalized_actions: actions in ``[-1, 1]^2`` mapped linearly onto the control bounds
            (as Stable-Baselines3 recommends); False takes ``[steering velocity [rad/s],
            acceleration [m/s^2]]`` directly.

    ``info`` holds ``"termination"``, the reason's name (``"running"`` while it runs).
    """

    metadata = {"render_modes": []}

    def __init__(self, bank: ScenarioBank | None = None, config: HighwayConfig | None = None,
                 device: str | torch.device = "cpu", seed: int = 0, normalized_actions: bool = True):
        self._setup(bank, 1, config, device, seed, normalized_actions)
        self.observation_space = observation_space(self.sim)
        self.action_space = _action_space(self.sim, normalized_actions)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.sim.set_seed(seed)
        self._td = self.sim.reset()
        return {k: v[0] for k, v in self._obs(self._td).items()}, {"termination": "running"}

    def step(self, action):
        if self._td is None:
            raise RuntimeError("HighwayGymEnv.step called before reset")
        self._td["action"] = self._action(action)
        out = self.sim.step(self._td)
        nxt = out["next"]
        self._td = step_mdp(out)
        info = {"termination": Termination(int(nxt["termination"][0])).label}
        return ({k: v[0] for k, v in self._obs(nxt).items()}, float(nxt["reward"][0, 0]),
                bool(nxt["terminated"][0, 0]), bool(nxt["truncated"][0, 0]), info)


class HighwayVectorEnv(_TorchBacked, VectorEnv):
    """The whole batch of :class:`~sadrl.envs.highway.HighwayEnv` as a gymnasium ``VectorEnv``.

    Args:
        num_envs: number of sub-environments.
        bank, config, device, seed, normalized_actions: as for :class:`HighwayGymEnv`.

    ``infos["termination"]`` is an int array of :class:`~sadrl.envs.metrics.Termination`
    codes; finished sub-envs also carry ``infos["final_obs"]`` (an object array of their
    last observations, ``None`` elsewhere) with the mask ``infos["_final_obs"]``.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int, bank: ScenarioBank | None = None, config: HighwayConfig | None = None,
                 device: str | torch.device = "cpu", seed: int = 0, normalized_actions: bool = True):
        self._setup(bank, num_envs, config, device, seed, normalized_actions)
        self.num_envs = num_envs
        self.single_observation_space = observation_space(self.sim)
        self.single_action_space = _action_space(self.sim, normalized_actions)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.sim.set_seed(seed)
        self._td = self.sim.reset()
        return self._obs(self._td), {}

    def step(self, actions):
        if self._td is None:
            raise RuntimeError("HighwayVectorEnv.step called before reset")
        self._td["action"] = self._action(actions)
        out, self._td = self.sim.step_and_maybe_reset(self._td)
        nxt = out["next"]
        done = nxt["done"][:, 0].cpu().numpy()
        infos = {"termination": nxt["termination"].cpu().numpy(), "_termination": np.ones(self.num_envs, bool)}
        if done.any():
            last = self._obs(nxt)
            final = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                final[i] = {k: v[i] for k, v in last.items()}
            infos["final_obs"], infos["_final_obs"] = final, done
        return (self._obs(self._td), nxt["reward"][:, 0].cpu().numpy(), nxt["terminated"][:, 0].cpu().numpy(),
                nxt["truncated"][:, 0].cpu().numpy(), infos)


def _register() -> None:
    if GYM_ID not in gym.registry:
        gym.register(id=GYM_ID, entry_point="sadrl.envs.gym_view:HighwayGymEnv")
    # The hierarchical view lives with the pilot and the shield (imported when made).
    if "sadrl/HighwayOptions-v0" not in gym.registry:
        gym.register(id="sadrl/HighwayOptions-v0", entry_point="sadrl.modules.gym_view:HighwayOptionsGymEnv")
