"""DDPG's update of plain MLP actors and critics, with the backward pass written out.

The networks are small (three hidden layers of 128) and a batch is 256 rows, so on one CPU
thread autograd's bookkeeping (graph nodes, the module calls, temporaries for every
gradient) costs about a third of an update. :class:`HandWrittenUpdate` runs the same
products (``addmm`` forward, ``mm`` for the weight and input gradients) into buffers
allocated once, and leaves each parameter's gradient in its ``.grad`` for the optimiser, so
optimiser states, checkpoints and exports are those of the autograd update. It applies to
networks that SB3 builds with ReLU (``Linear, ReLU, ..., Linear`` and, for the actor, a final
``Tanh``); :func:`plain_layers` says whether a network is one.
"""

from __future__ import annotations

from typing import NamedTuple

import torch as th
from torch import nn

_relu_gradient = th.ops.aten.threshold_backward
# MKL's single-thread sgemm is several times slower per flop when the product has few columns
# (a 128 x 19 weight gradient, a 256 x 6 action); below this many, the transposed product
# (many columns) is computed and transposed back.
NARROW = 32


class PlainMlp(NamedTuple):
    """A ``Linear, ReLU, ..., Linear`` network's linear layers, and whether a ``Tanh`` ends it."""

    layers: tuple[nn.Linear, ...]
    squashed: bool


def plain_layers(network: nn.Module) -> PlainMlp | None:
    """``network``'s layers if it is ``Linear, ReLU, ..., Linear[, Tanh]`` (a ``Sequential``),
    else None (it is then left to autograd)."""
    if not isinstance(network, nn.Sequential):
        return None
    modules = list(network)
    squashed = bool(modules) and type(modules[-1]) is nn.Tanh
    if squashed:
        modules = modules[:-1]
    if len(modules) % 2 == 0:
        return None
    for index, module in enumerate(modules):
        expected = nn.Linear if index % 2 == 0 else nn.ReLU
        if type(module) is not expected:
            return None
    return PlainMlp(tuple(modules[::2]), squashed)


class _Pass:
    """Forward and backward of one network shape on ``rows`` rows, into buffers reused by
    every network of that shape (a network and its target)."""

    def __init__(self, shape: PlainMlp, rows: int) -> None:
        widths = [layer.out_features for layer in shape.layers]
        self.outputs = [th.empty(rows, width) for width in widths]
        self.gradients = [th.empty(rows, width) for width in widths[:-1]]
        self.inputs = th.empty(rows, shape.layers[0].in_features)

    def forward(self, network: PlainMlp) -> th.Tensor:
        """The network's output on ``self.inputs``, each layer's output kept for backward."""
        values = self.inputs
        last = len(network.layers) - 1
        for index, (layer, output) in enumerate(zip(network.layers, self.outputs)):
            if 1 < layer.out_features < NARROW:
                output.copy_(th.addmm(layer.bias[:, None], layer.weight, values.t()).t())
            else:
                th.addmm(layer.bias, values, layer.weight.t(), out=output)
            if index < last:
                output.relu_()
            values = output
        if network.squashed:
            values.tanh_()
        return values

    def backward(self, network: PlainMlp, output_gradient: th.Tensor, weights: bool = True,
                 input_columns: slice | None = None) -> th.Tensor | None:
        """Backward from the gradient of the loss with respect to the last :meth:`forward`'s
        output: each parameter's gradient into its ``.grad`` (with ``weights``), and the
        gradient with respect to ``input_columns`` of the inputs (if given)."""
        gradient = output_gradient
        if network.squashed:
            output = self.outputs[-1]
            gradient = gradient * (1.0 - output * output)
        for index in range(len(network.layers) - 1, -1, -1):
            layer = network.layers[index]
            layer_inputs = self.outputs[index - 1] if index > 0 else self.inputs
            if weights:
                if layer.weight.grad is None:
                    layer.weight.grad = th.empty_like(layer.weight)
                if layer.bias.grad is None:
                    layer.bias.grad = th.empty_like(layer.bias)
                if layer.in_features < NARROW:
                    layer.weight.grad.copy_(th.mm(layer_inputs.t(), gradient).t())
                else:
                    th.mm(gradient.t(), layer_inputs, out=layer.weight.grad)
                th.sum(gradient, 0, out=layer.bias.grad)
            if index > 0:
                below = self.gradients[index - 1]
                th.mm(gradient, layer.weight, out=below)
                gradient = _relu_gradient(below, layer_inputs, 0)
            elif input_columns is not None:
                return th.mm(layer.weight[:, input_columns].t(), gradient.t()).t()
        return None


class UpdateLosses(NamedTuple):
    critic: th.Tensor
    actor: th.Tensor


class HandWrittenUpdate:
    """One DDPG update (critic on the TD target of the target networks, then the actor on the
    updated critic, then the targets by Polyak averaging), as :class:`ctr_core.learning.
    HerDDPG` defines it, on plain MLPs (:func:`plain_layers`).

    :param actor, critic, actor_target, critic_target: the networks (``mu`` and
        ``q_networks[0]``), taking eq. 5 features (and, the critics, the action after them)
    """

    def __init__(self, actor: PlainMlp, critic: PlainMlp, actor_target: PlainMlp,
                 critic_target: PlainMlp) -> None:
        self.networks = (actor, critic, actor_target, critic_target)
        self._rows = -1

    def _buffers(self, rows: int) -> None:
        if rows != self._rows:
            actor, critic = self.networks[:2]
            self._actor_pass, self._critic_pass = _Pass(actor, rows), _Pass(critic, rows)
            self._rows = rows

    def __call__(self, batch, gamma: float, action_l2: float, clip_target: bool,
                 critic_optimizer: th.optim.Optimizer,
                 actor_optimizer: th.optim.Optimizer) -> UpdateLosses:
        """Update the critic and the actor on ``batch`` (a ``TrainingBatch``) and step their
        optimisers; the losses before the steps. The targets are left to the caller.

        :param action_l2: weight of the mean squared action in the actor loss
        :param clip_target: clip TD targets to [-1 / (1 - gamma), 0]
        """
        actor, critic, actor_target, critic_target = self.networks
        with th.no_grad():
            rows, features = batch.features.shape
            self._buffers(rows)
            actor_pass, critic_pass = self._actor_pass, self._critic_pass
            actions = slice(features, None)

            actor_pass.inputs.copy_(batch.next_features)
            critic_pass.inputs[:, :features] = batch.next_features
            critic_pass.inputs[:, actions] = actor_pass.forward(actor_target)
            next_q = critic_pass.forward(critic_target)
            target = batch.rewards + (1 - batch.dones) * gamma * next_q
            if clip_target:
                target.clamp_(-1.0 / (1.0 - gamma), 0.0)

            critic_pass.inputs[:, :features] = batch.features
            critic_pass.inputs[:, actions] = batch.actions
            error = critic_pass.forward(critic) - target
            critic_loss = error.pow(2).mean()
            critic_pass.backward(critic, error.mul_(2.0 / error.numel()))
            critic_optimizer.step()

            actor_pass.inputs.copy_(batch.features)
            policy_actions = actor_pass.forward(actor)
            critic_pass.inputs[:, actions] = policy_actions
            q = critic_pass.forward(critic)
            actor_loss = -q.mean() + action_l2 * policy_actions.pow(2).mean()
            action_gradient = critic_pass.backward(
                critic, th.full_like(q, -1.0 / q.numel()), weights=False,
                input_columns=actions)
            action_gradient.add_(policy_actions, alpha=2.0 * action_l2 / policy_actions.numel())
            actor_pass.backward(actor, action_gradient)
            actor_optimizer.step()
        return UpdateLosses(critic_loss, actor_loss)
