"""Helpers for the hierarchy tests: drive a hierarchical env with a high-level policy."""

import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import step_mdp

from sadrl.modules.hierarchy import hierarchical_policy, make_env


class Schedule(TensorDictModuleBase):
    """A high-level policy that plays ``options(step)`` (an int, or a ``(B,)`` tensor) at every step."""

    decision_period = 0.0  # every step: the schedule, not the decision rule, says when options change

    def __init__(self, options):
        super().__init__()
        self.options, self.t = options, 0
        self.in_keys, self.out_keys = [("observation", "ego")], ["option"]

    def forward(self, td):
        value = torch.as_tensor(self.options(self.t), dtype=torch.long)
        td.set("option", value.expand(td.batch_size).clone())
        self.t += 1
        return td


def drive(bank, options, steps, batch_size=1, stop_when_done=True, scenarios=None, **env_kwargs):
    """Run ``steps`` steps; returns the per-step tensordicts (input and ``"next"``), the env and the pilot.

    ``scenarios``: sub-env ``i`` plays scenario ``scenarios[i]`` of the bank (default: drawn).
    """
    env, pilot = make_env(bank, batch_size=batch_size, **env_kwargs)
    if scenarios is not None:
        env.base_env.fix_scenarios(scenarios)
    policy = hierarchical_policy(Schedule(options), pilot)
    td = env.reset()
    out = []
    for _ in range(steps):
        td = env.step(policy(td))
        out.append(td.clone())
        if stop_when_done and bool(td["next", "done"].all()):
            break
        td = step_mdp(td, keep_other=True)
    return out, env, pilot
