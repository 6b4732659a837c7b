"""MRF's networks: every component's critics and policies as one batched network each.

Components sit on a leading tensor axis ``C = m + 1``: the ``m`` auxiliary components first, the
target component ``o`` last. A critic ensemble of ``K`` members per component is one MLP of
``C * K`` stacked members (weights ``[C * K, in, out]``, as EDAC's vectorised linear layer), so one
forward and one backward pass serve all of them.

Box actions: tanh-squashed diagonal Gaussian policies and critics ``Q(s, a)`` that read the action.
Discrete actions (SAC-Discrete, Christodoulou 2019): categorical policies and critics ``Q(s, .)`` with
one output per action.
"""

import itertools
import math
import pathlib
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import (
    BaseFeaturesExtractor,
    CombinedExtractor,
    FlattenExtractor,
    NatureCNN,
    get_actor_critic_arch,
)
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn


class Features(NamedTuple):
    """One batch of observations as the policies ``[B, F_pi]`` and the critics ``[B, F_q]`` read it."""

    actor: th.Tensor
    critic: th.Tensor


# As in SB3's SAC actor.
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


class BatchedLinear(nn.Module):
    """
    ``n_members`` independent linear layers applied as one batched matmul.

    Each member is initialised like ``nn.Linear``.

    :param in_features: input size
    :param out_features: output size
    :param n_members: how many independent layers are stacked on the leading axis
    """

    def __init__(self, in_features: int, out_features: int, n_members: int):
        super().__init__()
        self.in_features, self.out_features, self.n_members = in_features, out_features, n_members
        bound = 1.0 / math.sqrt(in_features)
        self.weight = nn.Parameter(th.empty(n_members, in_features, out_features).uniform_(-bound, bound))
        self.bias = nn.Parameter(th.empty(n_members, 1, out_features).uniform_(-bound, bound))

    def forward(self, x: th.Tensor) -> th.Tensor:
        # x: [n_members, batch, in_features] -> [n_members, batch, out_features]
        return th.baddbmm(self.bias, x, self.weight)

    def extra_repr(self) -> str:
        return f"in_features={self.in_features}, out_features={self.out_features}, n_members={self.n_members}"


def batched_mlp(
    input_dim: int, output_dim: int | None, net_arch: list[int], n_members: int, activation_fn: type[nn.Module]
) -> nn.Sequential:
    """SB3's ``create_mlp`` with every layer stacked ``n_members`` times (``output_dim=None``: hidden layers only)."""
    sizes = [input_dim, *net_arch]
    layers: list[nn.Module] = []
    for layer_in, layer_out in itertools.pairwise(sizes):
        layers += [BatchedLinear(layer_in, layer_out, n_members), activation_fn()]
    if output_dim is not None:
        layers.append(BatchedLinear(sizes[-1], output_dim, n_members))
    return nn.Sequential(*layers)


class ComponentCritics(nn.Module):
    """
    ``Q_{c,k}(s, a)`` for every component ``c`` and ensemble member ``k``.

    By default every ``(c, k)`` is a network of its own. With ``shared_trunk`` (the Hybrid Reward
    Architecture's shape), one torso ``h`` over the state alone serves every component and member, and
    every ``(c, k)`` has a small head of its own, one hidden layer over ``[h(s), a]``:
    ``Q_{c,k}(s, a) = w_{c,k} . act(h(s) U_{c,k} + a W_{c,k} + b_{c,k}) + v_{c,k}``. The torso and the state
    part ``h(s) U`` are one matmul each for all heads, so the torso costs what one SAC critic does and a
    value at another action costs only the heads' action part.

    :param features_dim: size of the flattened observation
    :param action_dim: size of the action input (Box), or 0 for critics ``Q(s, .)`` of Discrete actions
    :param n_outputs: 1 (Box), or the number of actions (Discrete)
    :param net_arch: hidden layer sizes of each member (of each torso, with ``shared_trunk``)
    :param n_components: ``C = m + 1``
    :param n_critics: ``K``, members per component
    :param activation_fn: activation between hidden layers
    :param shared_trunk: one state torso for all components and members, with a head for each
    :param head_dim: hidden size of each head, with ``shared_trunk``
    :param features_extractor: the extractor whose features ``[B, F]`` these critics read (``MRFPolicy.features``),
        kept here so that the critics' optimizer, train/eval mode, ``requires_grad_`` and Polyak update cover it
    """

    def __init__(
        self,
        features_dim: int,
        action_dim: int,
        n_outputs: int,
        net_arch: list[int],
        n_components: int,
        n_critics: int,
        activation_fn: type[nn.Module],
        shared_trunk: bool = False,
        head_dim: int = 32,
        features_extractor: BaseFeaturesExtractor | None = None,
    ):
        super().__init__()
        self.features_extractor = features_extractor
        self.n_components, self.n_critics, self.shared_trunk = n_components, n_critics, shared_trunk
        n_members = n_components * n_critics
        self._frozen_states: tuple[th.Tensor, th.Tensor] | None = None  # see `frozen_at`
        if not shared_trunk:
            self.q_net = batched_mlp(features_dim + action_dim, n_outputs, net_arch, n_members, activation_fn)
            return
        if not net_arch:
            raise ValueError("A shared critic trunk needs at least one hidden layer: give a non-empty net_arch.")
        self.trunk = batched_mlp(features_dim, None, net_arch, 1, activation_fn)
        # Each head's hidden layer reads [h(s), a], in a state part (column block c * K + k of one matrix:
        # one matmul for all heads) and an action part; initialised as nn.Linear over that input.
        bound = 1.0 / math.sqrt(net_arch[-1] + action_dim)
        self.head_state_weight = nn.Parameter(th.empty(1, net_arch[-1], n_members * head_dim).uniform_(-bound, bound))
        self.head_action_weight = nn.Parameter(th.empty(n_members, action_dim, head_dim).uniform_(-bound, bound))
        self.head_bias = nn.Parameter(th.empty(n_members, 1, head_dim).uniform_(-bound, bound))
        self.head_activation = activation_fn()
        self.q_net = nn.Sequential(BatchedLinear(head_dim, n_outputs, n_members))

    def forward(self, features: th.Tensor, actions: th.Tensor | None = None) -> th.Tensor:
        """
        :param features: ``[B, F]``
        :param actions: Box: one action per sample for all components ``[B, A]``, one per component
            ``[C, B, A]``, or one per member ``[C, K, B, A]``. Discrete: None
        :return: Box ``[C, K, B]``; Discrete, every action's value ``[C, K, B, n_actions]``
        """
        n_comp, n_crit = self.n_components, self.n_critics
        batch_size = features.shape[0]
        if actions is not None:
            if actions.dim() == 3:
                actions = actions.unsqueeze(1)  # [C, 1, B, A]
            actions = actions.expand(n_comp, n_crit, batch_size, actions.shape[-1]).reshape(
                n_comp * n_crit, batch_size, -1
            )
        if self.shared_trunk:
            q_values = self._shared_trunk_forward(features, actions)
        else:
            inputs = features.expand(n_comp * n_crit, *features.shape)  # [C * K, B, F]
            if actions is not None:
                inputs = th.cat([inputs, actions], dim=-1)  # [C * K, B, F + A]
            q_values = self.q_net(inputs)
        q_values = q_values.view(n_comp, n_crit, batch_size, -1)  # [C, K, B, n_outputs]
        return q_values if actions is None else q_values.squeeze(-1)

    @contextmanager
    def frozen_at(self, features: th.Tensor) -> Iterator[None]:
        """
        Within the block the parameters must not change, and the shared trunk's state part at ``features``
        (the same tensor object) is computed once for every action it is asked about.
        """
        self._frozen_states = (features, self._state_part(features)) if self.shared_trunk else None
        try:
            yield
        finally:
            self._frozen_states = None

    def _state_part(self, features: th.Tensor) -> th.Tensor:
        """``h(s) U_{c,k} + b_{c,k}`` for every head: ``[B, F]`` -> ``[C * K, B, D]``."""
        torso = self.trunk(features.unsqueeze(0))  # [1, B, H]
        state_part = th.bmm(torso, self.head_state_weight).view(features.shape[0], self.head_bias.shape[0], -1)
        return state_part.transpose(0, 1) + self.head_bias

    def _shared_trunk_forward(self, features: th.Tensor, actions: th.Tensor | None) -> th.Tensor:
        """Every ``(c, k)``'s head on the torso: ``[B, F]``, ``[C * K, B, A]`` -> ``[C * K, B, outputs]``."""
        if self._frozen_states is not None and self._frozen_states[0] is features:
            pre_activation = self._frozen_states[1]
        else:
            pre_activation = self._state_part(features)
        if actions is not None:
            pre_activation = th.baddbmm(pre_activation, actions, self.head_action_weight)
        return self.q_net(self.head_activation(pre_activation))

    def min_q(self, features: th.Tensor, actions: th.Tensor | None = None) -> th.Tensor:
        """Clipped double-Q: the minimum over each component's ensemble, ``[C, B]`` (Discrete ``[C, B, n_actions]``)."""
        return self(features, actions).min(dim=1).values

    def target_min_q_at(self, features: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        ``min_k Q_{o,k}(s, a)`` of the target component (the last) alone, at several actions per state (Box).

        Only the target's ``K`` members run, through their slices of the stacked weights, so rating ``N`` actions
        costs ``N / C`` of a forward pass of every component at them. With ``shared_trunk`` every head runs.

        :param features: ``[B, F]``
        :param actions: ``[N, B, A]``
        :return: ``[N, B]``
        """
        n_actions, batch_size = actions.shape[:2]
        features = features.repeat(n_actions, 1)  # [N * B, F]
        actions = actions.reshape(n_actions * batch_size, -1)  # [N * B, A]
        if self.shared_trunk:
            return self.min_q(features, actions)[-1].view(n_actions, batch_size)
        target_members = slice((self.n_components - 1) * self.n_critics, None)
        hidden = th.cat([features, actions], dim=-1).expand(self.n_critics, -1, -1)  # [K, N * B, F + A]
        for layer in self.q_net:
            if isinstance(layer, BatchedLinear):
                hidden = th.baddbmm(layer.bias[target_members], hidden, layer.weight[target_members])
            else:
                hidden = layer(hidden)
        return hidden.squeeze(-1).min(dim=0).values.view(n_actions, batch_size)


class ComponentPolicyNetworks(nn.Module):
    """
    One MLP per component from the state, ``[B, F] -> [C, B, output_dim]``.

    With ``shared_trunk`` the hidden layers are one torso for all components and each component has
    a linear head of its own (the Hybrid Reward Architecture's shape), so the torso costs what one
    SAC actor does.

    :param features_dim: size of the flattened observation
    :param output_dim: outputs of each component
    :param net_arch: hidden layer sizes
    :param n_components: ``C = m + 1``
    :param activation_fn: activation between hidden layers
    :param shared_trunk: one torso for all components, with a head per component
    :param features_extractor: the extractor whose features ``[B, F]`` these policies read (``MRFPolicy.features``),
        kept here so that the policies' optimizer and train/eval mode cover it
    """

    def __init__(
        self,
        features_dim: int,
        output_dim: int,
        net_arch: list[int],
        n_components: int,
        activation_fn: type[nn.Module],
        shared_trunk: bool = False,
        features_extractor: BaseFeaturesExtractor | None = None,
    ):
        super().__init__()
        self.features_extractor = features_extractor
        self.n_components = n_components
        if shared_trunk:
            self.trunk = batched_mlp(features_dim, None, net_arch, 1, activation_fn)
            trunk_dim = net_arch[-1] if net_arch else features_dim
            self.net = batched_mlp(trunk_dim, output_dim, [], n_components, activation_fn)
        else:
            self.trunk = None
            self.net = batched_mlp(features_dim, output_dim, net_arch, n_components, activation_fn)

    def forward(self, features: th.Tensor) -> th.Tensor:
        hidden = features.unsqueeze(0) if self.trunk is None else self.trunk(features.unsqueeze(0))  # [1, B, H]
        return self.net(hidden.expand(self.n_components, -1, -1))  # [C, B, output_dim]


class ComponentActors(ComponentPolicyNetworks):
    """
    ``pi_c(.|s)`` for every component: tanh-squashed diagonal Gaussians, as in SB3's SAC.

    :param features_dim: size of the flattened observation
    :param action_dim: size of the action
    :param net_arch: hidden layer sizes of each policy
    :param n_components: ``C = m + 1``
    :param activation_fn: activation between hidden layers
    :param shared_trunk: one torso for all components' policies, with a head per component
    :param features_extractor: the extractor whose features these policies read
    """

    def __init__(
        self,
        features_dim: int,
        action_dim: int,
        net_arch: list[int],
        n_components: int,
        activation_fn: type[nn.Module],
        shared_trunk: bool = False,
        features_extractor: BaseFeaturesExtractor | None = None,
    ):
        super().__init__(
            features_dim, 2 * action_dim, net_arch, n_components, activation_fn, shared_trunk, features_extractor
        )
        self.action_dim = action_dim

    def forward(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """
        :param features: ``[B, F]``
        :return: pre-tanh mean and log std, each ``[C, B, A]``
        """
        mean, log_std = super().forward(features).split(self.action_dim, dim=-1)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)


class ComponentCategoricalActors(ComponentPolicyNetworks):
    """
    ``pi_c(.|s)`` for every component, categorical over Discrete actions (SAC-Discrete).

    :param features_dim: size of the flattened observation
    :param n_actions: number of actions
    :param net_arch: hidden layer sizes of each policy
    :param n_components: ``C = m + 1``
    :param activation_fn: activation between hidden layers
    :param shared_trunk: one torso for all components' policies, with a head per component
    :param features_extractor: the extractor whose features these policies read
    """

    def forward(self, features: th.Tensor) -> th.Tensor:
        """``[B, F]`` -> log-probabilities of every action ``[C, B, n_actions]``."""
        return th.log_softmax(super().forward(features), dim=-1)


def squashed_gaussian_log_prob(pre_tanh: th.Tensor, mean: th.Tensor, log_std: th.Tensor) -> th.Tensor:
    """
    ``log pi(a|s)`` of ``a = tanh(u)``, ``u ~ N(mean, std)``, from ``u``, summed over action dimensions.

    The tanh correction ``log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u))`` is the numerically stable
    form (as in CleanRL and TF-Agents), so no ``atanh`` of a saturated action is needed.
    """
    gaussian = -0.5 * ((pre_tanh - mean) * th.exp(-log_std)).pow(2) - log_std - 0.5 * math.log(2 * math.pi)
    tanh_correction = 2.0 * (math.log(2.0) - pre_tanh - nn.functional.softplus(-2.0 * pre_tanh))
    return (gaussian - tanh_correction).sum(dim=-1)


def sample_squashed_gaussian(mean: th.Tensor, log_std: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    """Reparameterised sample: the action ``tanh(u)``, ``u`` itself and ``log pi(a|s)``."""
    pre_tanh = mean + th.exp(log_std) * th.randn_like(mean)
    return th.tanh(pre_tanh), pre_tanh, squashed_gaussian_log_prob(pre_tanh, mean, log_std)


class LambdaCalculator(nn.Module):
    """
    ``phi(s, a) -> z`` in ``R^(m - 1)``, the free coordinates of the affine set of Eq. 3 (Fig. 1).

    Discrete actions: ``phi(s)`` outputs ``z`` for every action.

    :param features_dim: size of the flattened observation
    :param action_dim: size of the action input (Box), or 0 (Discrete)
    :param n_outputs: 1 (Box), or the number of actions (Discrete)
    :param n_auxiliary: ``m`` (at least 2: with one auxiliary component ``w`` has no freedom)
    :param net_arch: hidden layer sizes
    :param activation_fn: activation between hidden layers
    """

    def __init__(
        self,
        features_dim: int,
        action_dim: int,
        n_outputs: int,
        n_auxiliary: int,
        net_arch: list[int],
        activation_fn: type[nn.Module],
    ):
        super().__init__()
        self.n_free = n_auxiliary - 1
        self.net = batched_mlp(features_dim + action_dim, self.n_free * n_outputs, net_arch, 1, activation_fn)

    def forward(self, features: th.Tensor, actions: th.Tensor | None = None) -> th.Tensor:
        """Box: ``[B, F]``, ``[B, A]`` -> ``z`` ``[m - 1, B]``. Discrete: ``[B, F]`` -> ``[m - 1, B, n_actions]``."""
        inputs = features if actions is None else th.cat([features, actions], dim=-1)
        z = self.net(inputs.unsqueeze(0)).squeeze(0)  # [B, (m - 1) * n_outputs]
        z = z.view(features.shape[0], self.n_free, -1).permute(1, 0, 2)  # [m - 1, B, n_outputs]
        return z if actions is None else z.squeeze(-1)


class MRFPolicy(BasePolicy):
    """
    The networks of MRF: component critics (and their targets), component policies, lambda calculator.

    The environment is acted in with the target policy ``pi_o`` (the last component).

    :param observation_space: observation space (Box, images included, Discrete, MultiDiscrete, MultiBinary or Dict)
    :param action_space: action space (Box or Discrete)
    :param lr_schedule: learning rate schedule, shared by every optimizer
    :param n_auxiliary: ``m``, the number of auxiliary components (0 is SAC)
    :param net_arch: hidden sizes of every policy and critic: a list, or a dict with ``pi`` and ``qf``
    :param lambda_net_arch: hidden sizes of the lambda calculator (default: those of the policies)
    :param activation_fn: activation function
    :param n_critics: ``K``, critics per component (2 is clipped double-Q; more for the EDAC option)
    :param share_critic_trunk: each of the ``K`` critics is one state torso shared by all components, with a
        head per component into which the action joins at the last hidden layer (Hybrid Reward Architecture),
        instead of one network per component: cheaper, less independent
    :param share_actor_trunk: the policies' hidden layers are one torso shared by all components, with a
        linear head per component; the torso then learns from every policy's loss, ``pi_o``'s included
    :param share_features_extractor: one features extractor for the policies and the critics, trained by the
        critic loss alone, instead of one each (docs/mrf.md, "Feature extractors")
    :param features_extractor_class: features extractor; its output must be flat
    :param features_extractor_kwargs: keyword arguments of the features extractor
    :param normalize_images: whether to divide image observations by 255
    :param optimizer_class: optimizer of every network
    :param optimizer_kwargs: extra keyword arguments of the optimizer
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box | spaces.Discrete,
        lr_schedule: Schedule,
        n_auxiliary: int = 0,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        lambda_net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        n_critics: int = 2,
        share_critic_trunk: bool = False,
        share_actor_trunk: bool = False,
        share_features_extractor: bool = False,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ):
        if n_critics < 1:
            raise ValueError(f"n_critics must be at least 1 (got {n_critics}); use 2 for clipped double-Q.")
        if n_auxiliary < 0:
            raise ValueError(f"n_auxiliary must be non-negative, got {n_auxiliary}")
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class,
            features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            squash_output=isinstance(action_space, spaces.Box),
            normalize_images=normalize_images,
        )
        if net_arch is None:
            net_arch = [256, 256]
        actor_arch, critic_arch = get_actor_critic_arch(net_arch)
        self.net_arch = net_arch
        self.lambda_net_arch = list(actor_arch) if lambda_net_arch is None else lambda_net_arch
        self.activation_fn = activation_fn
        self.n_auxiliary = n_auxiliary
        self.n_critics = n_critics
        self.share_critic_trunk = share_critic_trunk
        self.share_actor_trunk = share_actor_trunk
        self.n_components = n_auxiliary + 1
        # The component whose policy `predict` acts with: the target policy, but within `acting_as`.
        self.acting_component: int | th.Tensor = -1
        self.acting_at_mode: th.Tensor | None = None  # per observation, act at the mode (scheduled behaviour)

        self.share_features_extractor = share_features_extractor
        # One extractor for every component's policy and one for every critic (docs/mrf.md, "Feature extractors").
        actor_extractor = self.make_features_extractor()
        critic_extractor = actor_extractor if share_features_extractor else self.make_features_extractor()
        self.discrete = isinstance(action_space, spaces.Discrete)
        # Box critics and lambda calculators read the action; Discrete ones output a value per action.
        if self.discrete:
            action_dim, n_outputs = 0, int(action_space.n)
            actor_class: type[ComponentPolicyNetworks] = ComponentCategoricalActors
        else:
            action_dim, n_outputs = int(action_space.shape[0]), 1
            actor_class = ComponentActors
        self.actor = actor_class(
            actor_extractor.features_dim,
            n_outputs if self.discrete else action_dim,
            actor_arch,
            self.n_components,
            activation_fn,
            share_actor_trunk,
            features_extractor=actor_extractor,
        )

        def make_critics(features_extractor: BaseFeaturesExtractor) -> ComponentCritics:
            return ComponentCritics(
                features_extractor.features_dim,
                action_dim,
                n_outputs,
                critic_arch,
                self.n_components,
                n_critics,
                activation_fn,
                shared_trunk=share_critic_trunk,
                features_extractor=features_extractor,
            )

        self.critic = make_critics(critic_extractor)
        # The target critics never share an extractor: theirs follows the critics' by Polyak averaging.
        self.critic_target = make_critics(self.make_features_extractor())
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        # Always in eval mode, as SB3's: BatchNorm uses the statistics copied from the critics, Dropout is off.
        self.critic_target.train(False)
        # The lambda calculator reads the critics' features, as a constant: it weighs the critics' values.
        self.lambda_net = (
            LambdaCalculator(
                critic_extractor.features_dim, action_dim, n_outputs, n_auxiliary, self.lambda_net_arch, activation_fn
            )
            if n_auxiliary > 1
            else None
        )
        # Running scale of each component's |advantage|, for the advantage fusion; NaN until first set.
        self.register_buffer("advantage_scale", th.full((self.n_components,), float("nan")))

        def make_optimizer(parameters: Iterable[nn.Parameter]) -> th.optim.Optimizer:
            return self.optimizer_class(parameters, lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]

        # A shared extractor learns from the critic loss alone: the policies read its features detached.
        actor_parameters = [
            parameter
            for name, parameter in self.actor.named_parameters()
            if not (share_features_extractor and name.startswith("features_extractor."))
        ]
        self.actor.optimizer = make_optimizer(actor_parameters)
        self.critic.optimizer = make_optimizer(self.critic.parameters())
        if self.lambda_net is not None:
            self.lambda_net.optimizer = make_optimizer(self.lambda_net.parameters())

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                n_auxiliary=self.n_auxiliary,
                net_arch=self.net_arch,
                lambda_net_arch=self.lambda_net_arch,
                activation_fn=self.activation_fn,
                n_critics=self.n_critics,
                share_critic_trunk=self.share_critic_trunk,
                share_actor_trunk=self.share_actor_trunk,
                share_features_extractor=self.share_features_extractor,
                lr_schedule=self._dummy_schedule,  # not needed to load the policy alone
                optimizer_class=self.optimizer_class,
                optimizer_kwargs=self.optimizer_kwargs,
                features_extractor_class=self.features_extractor_class,
                features_extractor_kwargs=self.features_extractor_kwargs,
            )
        )
        return data

    def features(self, obs: PyTorchObs, critic: ComponentCritics | None = None) -> Features:
        """
        The observation as every network reads it: through the policies' extractor and the critics'.

        :param critic: whose extractor gives the critics' features: ``self.critic`` (default) or ``self.critic_target``
        """
        critic = self.critic if critic is None else critic
        critic_features = self.extract_features(obs, critic.features_extractor)  # [B, F_q]
        if self.share_features_extractor and critic is self.critic:
            return Features(critic_features.detach(), critic_features)
        return Features(self.actor_features(obs), critic_features)

    def actor_features(self, obs: PyTorchObs) -> th.Tensor:
        """The policies' features ``[B, F_pi]``; detached when the extractor is shared, which the critic loss trains."""
        features = self.extract_features(obs, self.actor.features_extractor)
        return features.detach() if self.share_features_extractor else features

    def component_action(
        self, obs: PyTorchObs, component: int | th.Tensor = -1, deterministic: bool | th.Tensor = False
    ) -> th.Tensor:
        """
        An action of ``pi_component`` (default: the target policy ``pi_o``); Box actions lie in ``[-1, 1]``.

        :param component: one component for the whole batch, or one per sample ``[B]`` (scheduled behaviour)
        :param deterministic: the mode for the whole batch, or per sample ``[B]`` (bool)
        """
        outputs = self.actor(self.actor_features(obs))  # Box: mean and log std [C, B, A]; Discrete: [C, B, n_actions]
        # Indexes the component axis: all of it at one component, or sample b at component[b].
        index = (
            (component, th.arange(len(component), device=component.device)) if th.is_tensor(component) else component
        )
        at_mode = th.as_tensor(deterministic, device=self.device)
        if self.discrete:
            log_probs = outputs[index]  # [B, n_actions]
            mode = log_probs.argmax(dim=-1)
            if at_mode.all():
                return mode
            return th.where(at_mode, mode, th.distributions.Categorical(logits=log_probs).sample())
        mean, log_std = outputs[0][index], outputs[1][index]  # [B, A]
        if at_mode.all():
            return th.tanh(mean)
        noise = th.exp(log_std) * th.randn_like(mean)
        return th.tanh(mean + th.where(at_mode.unsqueeze(-1), 0.0, noise))  # mean: [B, A]

    @contextmanager
    def acting_as(self, component: int | th.Tensor, at_mode: th.Tensor | None = None) -> Iterator[None]:
        """
        Within the block, ``predict`` uses ``pi_component`` instead of ``pi_o``: one component (to evaluate an
        auxiliary policy), or one per observation of the batch (scheduled behaviour).

        :param at_mode: per observation, whether its component acts at its mode even where ``predict`` samples
            (``TransferConfig.auxiliary_at_mode``); None: as ``predict`` says
        """
        previous = self.acting_component, self.acting_at_mode
        self.acting_component, self.acting_at_mode = component, at_mode
        try:
            yield
        finally:
            self.acting_component, self.acting_at_mode = previous

    def forward(self, obs: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        at_mode = deterministic if deterministic or self.acting_at_mode is None else self.acting_at_mode
        return self.component_action(observation, self.acting_component, deterministic=at_mode)

    @property
    def target_actor(self) -> "TargetActor":
        """``pi_o`` with the surface of SAC's ``Actor`` (``model.actor``): a view onto these networks."""
        return TargetActor(self)

    def set_training_mode(self, mode: bool) -> None:
        """Train or eval mode of every network and its extractor; the target critics stay in eval mode."""
        self.actor.train(mode)
        self.critic.train(mode)
        if self.lambda_net is not None:
            self.lambda_net.train(mode)
        self.training = mode


class TargetActor:
    """
    The target policy ``pi_o`` with the surface of SAC's ``Actor``: ``model.actor``.

    A view onto ``MRFPolicy``'s batched policy networks, not a copy: it holds no parameter of its own, so training
    moves it and ``model.actor(obs)`` is always the current ``pi_o``. The auxiliary policies are reached through
    ``MRFPolicy.component_action``, and every component's outputs at once through ``model.policy.actor``.

    :param policy: the policy whose last component this is
    """

    def __init__(self, policy: "MRFPolicy"):
        self.policy = policy

    @property
    def features_extractor(self) -> BaseFeaturesExtractor:
        return self.policy.actor.features_extractor

    @property
    def optimizer(self) -> th.optim.Optimizer:
        """The optimizer of every component's policy, ``pi_o``'s included (the networks are one batch)."""
        return self.policy.actor.optimizer

    @property
    def device(self) -> th.device:
        return self.policy.device

    def __call__(self, obs: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self.forward(obs, deterministic)

    def forward(self, obs: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        """``pi_o``'s action for an observation tensor, as SAC's ``Actor.forward``: Box actions lie in ``[-1, 1]``."""
        return self.policy.component_action(obs, -1, deterministic=deterministic)

    def action_log_prob(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor]:
        """A sampled action of ``pi_o`` and its ``log pi_o(a|s)`` ``[B]``, as SAC's ``Actor.action_log_prob``."""
        outputs = self.policy.actor(self.policy.actor_features(obs))
        if self.policy.discrete:
            distribution = th.distributions.Categorical(logits=outputs[-1])  # [B, n_actions]
            action = distribution.sample()
            return action, distribution.log_prob(action)
        action, _, log_prob = sample_squashed_gaussian(outputs[0][-1], outputs[1][-1])  # [B, A], [B]
        return action, log_prob

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """SB3's ``predict`` with ``pi_o``, whichever component is acting (an action in the env's own space)."""
        with self.policy.acting_as(-1):
            return self.policy.predict(observation, state, episode_start, deterministic)

    def set_training_mode(self, mode: bool) -> None:
        self.policy.actor.train(mode)

    def save(self, path: str | pathlib.Path) -> None:
        """Save the policy this view reads (every component's networks): SB3's ``BasePolicy.save``."""
        self.policy.save(str(path))

    @classmethod
    def load(cls, path: str | pathlib.Path, device: th.device | str = "auto") -> "TargetActor":
        """The ``pi_o`` of a policy saved by ``TargetActor.save`` (its constructor data names its extractor)."""
        return cls(MRFPolicy.load(str(path), device=device))


class CnnPolicy(MRFPolicy):
    """``MRFPolicy`` over image observations, through SB3's ``NatureCNN`` (images of at least 36x36)."""

    def __init__(self, *args: Any, features_extractor_class: type[BaseFeaturesExtractor] = NatureCNN, **kwargs: Any):
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)


class MultiInputPolicy(MRFPolicy):
    """``MRFPolicy`` over Dict observations, through SB3's ``CombinedExtractor`` (a NatureCNN per image key)."""

    def __init__(
        self, *args: Any, features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor, **kwargs: Any
    ):
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)


MlpPolicy = MRFPolicy
