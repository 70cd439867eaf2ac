"""The batched highway simulator: state, dynamics, geometry, road, traffic, metrics, observation, the env."""

from sadrl.envs.bank import BankError, ScenarioBank
from sadrl.envs.config import HighwayConfig, RewardConfig
from sadrl.envs.highway import HighwayEnv
from sadrl.envs.metrics import REASONS, Termination

__all__ = ["BankError", "ScenarioBank", "HighwayConfig", "RewardConfig", "HighwayEnv", "Termination", "REASONS"]
