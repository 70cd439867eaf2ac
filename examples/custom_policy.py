"""Write your own high-level policy, run it with the pilot and the shield, get the termination shares.

    python examples/custom_policy.py

A high-level policy is any TensorDictModule that writes "option" (an index into
sadrl.modules.options.OPTIONS). `evaluate` puts the pilot behind it and the shield on the
environment, plays every scenario of the set once and counts how the episodes ended.
"""

import torch
from tensordict.nn import TensorDictModule

from sadrl.envs.observation import NEIGHBOR_FEATURES, NEIGHBOR_SLOTS
from sadrl.evaluate import evaluate
from sadrl.modules.baselines import RuleBasedDriver, maintain_policy
from sadrl.modules.options import option_index
from sadrl.modules.shield import safest_allowed
from sadrl.scenarios.building import ensure_default_set
from sadrl.scenarios.cache import load_set

LEAD, GAP = NEIGHBOR_SLOTS.index("lead"), NEIGHBOR_FEATURES.index("gap")
SENSOR_RANGE = 100.0  # [m], HighwayConfig().sensor_range: the scale of the gap feature


def cautious(neighbors: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Keep the lane; brake hard within 20 m of the lead, brake within 40 m, else keep the speed."""
    gap = neighbors[..., LEAD, GAP] * SENSOR_RANGE
    lon = torch.where(gap < 20.0, 3, torch.where(gap < 40.0, 2, 1))  # hard brake, brake, maintain
    option = option_index("keep_lane", 0) + lon
    return safest_allowed(option, mask)  # stay inside the shield's mask


def main() -> None:
    policy = TensorDictModule(cautious, in_keys=[("observation", "neighbors"), "action_mask"], out_keys=["option"])
    bank = load_set(ensure_default_set(), split="test")  # built on first use, then cached
    for name, high_level in (("cautious", policy), ("maintain", maintain_policy()), ("rule-based", RuleBasedDriver())):
        result = evaluate(high_level, bank)
        shares = ", ".join(f"{reason} {share:.0%}" for reason, share in result.shares.items())
        print(f"{name:>10}: {shares}  ({result.episodes} episodes)")


if __name__ == "__main__":
    main()
