"""Gymnasium views: of the simulator (one sub-env, the whole batch) and of the hierarchical env.

Importing this package registers both ids. ``gymnasium.make("sadrl/Highway-v0")`` gives
:class:`HighwayGymEnv`, one sub-env of the simulator with continuous controls (what
Stable-Baselines3 wraps); ``gymnasium.make_vec("sadrl/Highway-v0", num_envs=N)`` gives
:class:`HighwayVectorEnv`, the whole batch stepped at once (``autoreset_mode=`` ``NEXT_STEP``,
the default, or ``SAME_STEP``).

``gymnasium.make("sadrl/HighwayOptions-v0")`` gives :class:`HighwayOptionsGymEnv`, one sub-env
of the hierarchical environment whose action is an option index (``Discrete(12)``); the pilot
and the shield run inside. One ``step`` is one decision: the option runs, at the simulator's
0.1 s, until the decision rule (:mod:`sadrl.modules.decisions`) calls for the next decision or
the episode ends; the reward is the sum over those steps and ``info["steps"]`` their number.
``options=OptionConfig(decision_period=0.1)`` steps 0.1 s at a time. The shield's mask is in
the observation (``"action_mask"``, ``MultiBinary(12)``), in ``info["action_mask"]`` and from
:meth:`HighwayOptionsGymEnv.action_masks` (the method sb3-contrib's ``MaskablePPO`` calls).
``gymnasium.make_vec("sadrl/HighwayOptions-v0", num_envs=N)`` gives
:class:`HighwayOptionsVectorEnv`, ``N`` of them in one batched simulator.

Without ``bank=`` the views play the train split of the embedded default set. All take
``render_mode="rgb_array"`` (frames in the ego's frame of reference, :mod:`sadrl.envs.render`).
``gymnasium.make("sadrl.gym_views:sadrl/Highway-v0")`` imports this package first.
"""

from __future__ import annotations

import gymnasium as gym

from sadrl.gym_views.highway import HighwayGymEnv, HighwayVectorEnv
from sadrl.gym_views.options import HighwayOptionsGymEnv
from sadrl.gym_views.options_vector import HighwayOptionsVectorEnv
from sadrl.gym_views.spaces import observation_space

__all__ = ["HighwayGymEnv", "HighwayVectorEnv", "HighwayOptionsGymEnv", "HighwayOptionsVectorEnv", "GYM_ID",
           "OPTIONS_GYM_ID", "observation_space", "register"]

GYM_ID = "sadrl/Highway-v0"
OPTIONS_GYM_ID = "sadrl/HighwayOptions-v0"


def register() -> None:
    """Register ``sadrl/Highway-v0`` and ``sadrl/HighwayOptions-v0`` with gymnasium (once)."""
    for env_id, entry, vector in ((GYM_ID, "HighwayGymEnv", "HighwayVectorEnv"),
                                  (OPTIONS_GYM_ID, "HighwayOptionsGymEnv", "HighwayOptionsVectorEnv")):
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=f"sadrl.gym_views:{entry}",
                         vector_entry_point=f"sadrl.gym_views:{vector}")


register()
