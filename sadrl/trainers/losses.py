"""A loss TorchRL lacks: QR-DQN (Dabney et al. 2018, "Distributional RL with Quantile Regression").

The value network outputs ``N`` quantiles per option; the loss regresses the taken option's
quantiles towards the target quantiles ``r + gamma (1 - terminated) theta'_j(s', a*)`` with the
quantile Huber loss, where ``a*`` is the greedy allowed option of the target network (the mean
of its quantiles) and ``theta'`` are the target network's quantiles.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torch import Tensor
from torchrl.objectives import LossModule

__all__ = ["QRDQNLoss", "quantile_huber_loss"]


def quantile_huber_loss(theta: Tensor, target: Tensor, kappa: float = 1.0) -> Tensor:
    """Quantile Huber loss of predicted quantiles ``theta`` ``(B, N)`` against target samples ``(B, M)``.

    With ``tau_i = (2 i + 1) / (2 N)`` and ``u_ij = target_j - theta_i``:
    ``rho_ij = |tau_i - 1{u_ij < 0}| * H_kappa(u_ij) / kappa``, ``H_kappa`` the Huber loss
    (``u^2 / 2`` within ``kappa``, ``kappa (|u| - kappa / 2)`` beyond). Returns ``(B,)``:
    the sum over ``i`` of the mean over ``j``.
    """
    n = theta.shape[-1]
    tau = (torch.arange(n, device=theta.device, dtype=theta.dtype) + 0.5) / n
    u = target[..., None, :] - theta[..., :, None]  # (B, N, M)
    huber = torch.where(u.abs() <= kappa, 0.5 * u.pow(2), kappa * (u.abs() - 0.5 * kappa))
    weight = (tau[:, None] - (u.detach() < 0).to(theta.dtype)).abs()
    return (weight * huber / kappa).mean(-1).sum(-1)


class QRDQNLoss(LossModule):
    """QR-DQN as a TorchRL :class:`~torchrl.objectives.LossModule`.

    Args:
        value_network: writes ``"quantiles"`` ``(..., N, A)`` and the greedy allowed action
            (e.g. :func:`sadrl.modules.networks.make_q_network` with ``num_outputs_per_option=N``).
        gamma: discount.
        kappa: the Huber threshold.
        delay_value: keep target parameters (updated by ``SoftUpdate`` / ``HardUpdate``).

    Keys (``set_keys``): ``quantiles``, ``action`` (a categorical index), ``reward``, ``done``,
    ``terminated``. The output holds ``"loss"`` and, for inspection, ``"td_error"`` (the mean
    quantile gap).
    """

    @dataclass
    class _AcceptedKeys:
        quantiles: NestedKey = "quantiles"
        action: NestedKey = "action"
        reward: NestedKey = "reward"
        done: NestedKey = "done"
        terminated: NestedKey = "terminated"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    value_network: TensorDictModule
    value_network_params: TensorDictParams
    target_value_network_params: TensorDictParams

    def __init__(self, value_network, *, gamma: float = 0.99, kappa: float = 1.0, delay_value: bool = True):
        super().__init__()
        self.register_buffer("gamma", torch.tensor(float(gamma)))
        self.kappa = float(kappa)
        self.delay_value = delay_value
        self.convert_to_functional(value_network, "value_network", create_target_params=delay_value)

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    @staticmethod
    def _taken(quantiles: Tensor, action: Tensor) -> Tensor:
        """``(B, N)`` quantiles of the options ``action`` ``(B,)`` (or ``(B, 1)``)."""
        index = action.reshape(-1, 1, 1).expand(-1, quantiles.shape[-2], 1)
        return quantiles.reshape(-1, *quantiles.shape[-2:]).gather(-1, index).squeeze(-1)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        keys = self.tensor_keys
        td = tensordict.reshape(-1)
        current = td.clone(False)
        with self.value_network_params.to_module(self.value_network):
            self.value_network(current)
        theta = self._taken(current.get(keys.quantiles), td.get(keys.action))
        with torch.no_grad():
            nxt = td.get("next").clone(False)
            params = self.target_value_network_params if self.delay_value else self.value_network_params.detach()
            with params.to_module(self.value_network):
                self.value_network(nxt)
            next_theta = self._taken(nxt.get(keys.quantiles), nxt.get(keys.action))
            reward = td.get(("next", keys.reward)).reshape(-1, 1).to(theta.dtype)
            terminated = td.get(("next", keys.terminated), default=td.get(("next", keys.done))).reshape(-1, 1)
            # Options that ran k steps discount by gamma ** k (``"steps_to_next_obs"``, 1 where absent).
            steps = td.get("steps_to_next_obs", None)
            discount = self.gamma if steps is None else self.gamma ** steps.reshape(-1, 1).to(theta.dtype)
            target = reward + discount * (~terminated).to(theta.dtype) * next_theta
        loss = quantile_huber_loss(theta, target, self.kappa)
        return TensorDict({"loss": loss.mean(), "td_error": (target.mean(-1) - theta.mean(-1)).abs().mean().detach()})
