"""Gymnasium views: of the simulator (one sub-env, the whole batch) and of the hierarchical env.

Importing this module registers both ids. ``gymnasium.make("sadrl/Highway-v0")`` gives
:class:`HighwayGymEnv`, one sub-env of the simulator with continuous controls (what
Stable-Baselines3 wraps); :class:`HighwayVectorEnv` steps the whole batch at once and resets
finished sub-envs in the same step (``AutoresetMode.SAME_STEP``: the returned observation is
the new episode's first, the last one is in ``info["final_obs"]``).

``gymnasium.make("sadrl/HighwayOptions-v0")`` gives :class:`HighwayOptionsGymEnv`, one sub-env
of the hierarchical environment whose action is an option index (``Discrete(12)``); the pilot
and the shield run inside. One ``step`` is one decision: the option runs, at the simulator's
0.1 s, until the decision rule (:mod:`sadrl.modules.decisions`) calls for the next decision or
the episode ends; the reward is the sum over those steps and ``info["steps"]`` their number.
``options=OptionConfig(decision_period=0.1)`` steps 0.1 s at a time. The shield's mask is in
the observation (``"action_mask"``, ``MultiBinary(12)``), in ``info["action_mask"]`` and from
:meth:`HighwayOptionsGymEnv.action_masks` (the method sb3-contrib's ``MaskablePPO`` calls).

``gymnasium.make("sadrl.gym_views:sadrl/Highway-v0")`` imports this module first.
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
from sadrl.modules.decisions import DecisionRule
from sadrl.modules.hierarchy import make_env
from sadrl.modules.options import NUM_OPTIONS, OptionConfig
from sadrl.modules.shield import ShieldConfig
from sadrl.scenarios.builders import random_traffic_bank

__all__ = ["HighwayGymEnv", "HighwayVectorEnv", "HighwayOptionsGymEnv", "GYM_ID", "OPTIONS_GYM_ID",
           "observation_space", "register"]

GYM_ID = "sadrl/Highway-v0"
OPTIONS_GYM_ID = "sadrl/HighwayOptions-v0"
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


class HighwayOptionsGymEnv(gym.Env):
    """One sub-env of the hierarchical environment behind the gymnasium API.

    Args:
        bank: scenarios (default: a small random-traffic bank).
        config: environment settings.
        device: torch device of the simulation.
        seed: seed used until ``reset(seed=...)`` sets another.
        options: what the options mean.
        shield: the shield's thresholds (``ShieldConfig(enabled=False)``: no shield).

    ``info`` holds ``"termination"`` (the reason's name), ``"action_mask"`` (bool, 12),
    ``"shield_intervened"`` (at any of the steps), ``"executed_option"`` (what the pilot executed
    last) and ``"steps"`` (simulator steps the option ran).
    """

    metadata = {"render_modes": []}

    def __init__(self, bank: ScenarioBank | None = None, config: HighwayConfig | None = None,
                 device: str | torch.device = "cpu", seed: int = 0, options: OptionConfig | None = None,
                 shield: ShieldConfig | None = None):
        bank = bank if bank is not None else _default_bank()
        self.env, self.pilot = make_env(bank, 1, config, device, seed, options, shield)
        self.rule = DecisionRule(self.pilot.options.decision_period, self.pilot.dt)
        base = observation_space(self.env.base_env)
        self.observation_space = spaces.Dict({**base.spaces, "action_mask": spaces.MultiBinary(NUM_OPTIONS)})
        self.action_space = spaces.Discrete(NUM_OPTIONS)
        self._td = None

    def _obs(self, td) -> dict[str, np.ndarray]:
        out = {k: td["observation", k][0].cpu().numpy() for k in _OBS_KEYS}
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
        info = {"termination": Termination(int(nxt["termination"][0])).label, "action_mask": self.action_masks(),
                "shield_intervened": intervened, "executed_option": int(nxt["executed_option"][0]), "steps": steps}
        return (self._obs(nxt), reward, bool(nxt["terminated"][0, 0]), bool(nxt["truncated"][0, 0]), info)

    def _decides_next(self, proposal: torch.Tensor) -> bool:
        """Whether the decision rule would choose anew at the current state."""
        probe = self._td.select(*(k for k in self.rule.in_keys if k in self._td.keys(True))).clone()
        probe["option"] = proposal
        return bool(self.rule(probe)["decision"][0])


def register() -> None:
    """Register ``sadrl/Highway-v0`` and ``sadrl/HighwayOptions-v0`` with gymnasium (once)."""
    for env_id, entry in ((GYM_ID, "HighwayGymEnv"), (OPTIONS_GYM_ID, "HighwayOptionsGymEnv")):
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=f"sadrl.gym_views:{entry}")


register()
