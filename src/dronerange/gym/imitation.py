"""Behaviour cloning of a rule policy into a Stable-Baselines3 policy (the ``rl`` extra).

:func:`behaviour_clone` fits an sb3-contrib ``MaskableActorCriticPolicy`` (the policy of
``MaskablePPO("MlpPolicy", env)`` on ``dronerange/DroneRangeFlat-v0``) to
:class:`~dronerange.gym.rollouts.Demonstrations`: the actor by the masked cross-entropy of
the demonstrated actions, the critic by the squared error to the demonstrated discounted
returns, so that PPO can fine-tune from a policy that already acts like the expert and a value
function that already knows what that policy earns. :func:`policy_of` turns a trained model
into a :data:`~dronerange.gym.rollouts.Policy` for
:func:`~dronerange.gym.rollouts.evaluate` (deterministic, masked).

torch is imported when a function runs, so the module imports without the ``rl`` extra.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dronerange.errors import ParameterError
from dronerange.gym.rollouts import Demonstrations, Policy


def behaviour_clone(policy: Any, demos: Demonstrations, *, epochs: int = 30,
                    batch_size: int = 256, learning_rate: float = 1e-3,
                    value_coef: float = 0.5, seed: int = 0) -> list[float]:
    """Fit ``policy`` (a ``MaskableActorCriticPolicy``) to ``demos``; the loss per epoch.

    Minibatches of ``batch_size`` steps in an order drawn from ``seed``, Adam at
    ``learning_rate``; the loss of a batch is the mean negative log-likelihood of the
    demonstrated actions under the masked policy plus ``value_coef`` times the mean squared
    error of the values to ``demos.returns``. The policy is left in evaluation mode.
    """
    import torch

    if len(demos) == 0:
        raise ParameterError("no demonstrations to clone (no steps recorded)")
    if epochs < 1 or batch_size < 1 or not learning_rate > 0 or value_coef < 0:
        raise ParameterError("epochs and batch_size must be >= 1, learning_rate > 0 and "
                             f"value_coef >= 0; got {epochs}, {batch_size}, {learning_rate}, "
                             f"{value_coef}")
    device = policy.device

    def tensor(a: np.ndarray, dtype: Any) -> Any:
        return torch.as_tensor(a, dtype=dtype, device=device)

    obs = tensor(demos.observations, torch.float32)
    masks, actions = tensor(demos.masks, torch.bool), tensor(demos.actions, torch.int64)
    returns = tensor(demos.returns, torch.float32)
    generator = torch.Generator().manual_seed(seed)
    optimizer = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    policy.set_training_mode(True)
    losses = []
    for _ in range(epochs):
        order, total = torch.randperm(len(demos), generator=generator), 0.0
        for start in range(0, len(demos), batch_size):
            batch = order[start:start + batch_size].to(device)
            distribution = policy.get_distribution(obs[batch], action_masks=masks[batch])
            values = policy.predict_values(obs[batch]).flatten()
            loss = (-distribution.log_prob(actions[batch]).mean()
                    + value_coef * torch.nn.functional.mse_loss(values, returns[batch]))
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            total += float(loss.detach()) * len(batch)
        losses.append(total / len(demos))
    policy.set_training_mode(False)
    return losses


def policy_of(model: Any) -> Policy:
    """``model`` (``MaskablePPO``) acting deterministically within ``info["action_mask"]``."""

    def act(obs: Any, info: dict[str, Any]) -> int:
        action, _ = model.predict(obs, action_masks=info["action_mask"], deterministic=True)
        return int(action)

    return act
