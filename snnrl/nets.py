"""Dense layers and MLPs: the deep critic and the classical DDPG actor (SPEC §5).

Weights are stored (in, out) so a batch multiplies as `x @ W + b`, and start from
PyTorch's default uniform init U(-1/sqrt(in), 1/sqrt(in)) for weight and bias
(what Tang et al.'s and Lillicrap et al.'s code ran with).
"""

import numpy as np

from snnrl.autograd import Tensor, concat

ACTIVATIONS = {
    None: lambda x: x,
    "relu": Tensor.relu,
    "tanh": Tensor.tanh,
    "sigmoid": Tensor.sigmoid,
}


class Linear:
    """y = x W + b with W of shape (in, out)."""

    def __init__(self, n_in, n_out, rng, dtype=np.float32):
        bound = 1.0 / np.sqrt(n_in)  # PyTorch nn.Linear default (kaiming_uniform, a=sqrt(5))
        self.weight = Tensor(rng.uniform(-bound, bound, (n_in, n_out)).astype(dtype), requires_grad=True)
        self.bias = Tensor(rng.uniform(-bound, bound, n_out).astype(dtype), requires_grad=True)

    def __call__(self, x):
        return x @ self.weight + self.bias

    def parameters(self):
        return [self.weight, self.bias]


class MLP:
    """Linear layers of `sizes` with `activation` between them and `out_activation` last.

    After each call, `self.preactivation` holds the last layer's input to
    `out_activation` (the DDPG option `preact_penalty` keeps a tanh out of saturation).
    """

    def __init__(self, sizes, activation="relu", out_activation=None, rng=None, dtype=np.float32):
        for name in (activation, out_activation):
            if name not in ACTIVATIONS:
                raise ValueError(f"unknown activation {name!r}; valid: {sorted(map(str, ACTIVATIONS))}")
        if len(sizes) < 2:
            raise ValueError(f"MLP needs at least an input and an output size, got {sizes}")
        rng = np.random.default_rng() if rng is None else rng
        self.sizes = tuple(int(n) for n in sizes)
        self.layers = [Linear(a, b, rng, dtype) for a, b in zip(self.sizes[:-1], self.sizes[1:])]
        self.activation, self.out_activation = ACTIVATIONS[activation], ACTIVATIONS[out_activation]
        self.preactivation = None

    def __call__(self, *inputs):
        """Forward; several inputs (e.g. obs and action for the critic) are concatenated."""
        x = inputs[0] if len(inputs) == 1 else concat(inputs, axis=-1)
        x = x if isinstance(x, Tensor) else Tensor(np.asarray(x, dtype=self.layers[0].weight.dtype))
        for layer in self.layers[:-1]:
            x = self.activation(layer(x))
        self.preactivation = self.layers[-1](x)
        return self.out_activation(self.preactivation)

    def parameters(self):
        return [p for layer in self.layers for p in layer.parameters()]

    def state_dict(self):
        return named_parameters(self.layers)

    def load_state_dict(self, state):
        load_named(self.state_dict(), state)


def named_parameters(layers):
    """{"layers.{i}.weight": W, "layers.{i}.bias": b} in layer order (the tensors, not copies)."""
    named = {}
    for i, layer in enumerate(layers):
        named[f"layers.{i}.weight"] = layer.weight
        named[f"layers.{i}.bias"] = layer.bias
    return named


def load_named(own, state):
    """Copy arrays from `state` into the tensors of `own`; refuse any mismatch, naming it."""
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    wrong = [f"{k}: expected {own[k].shape}, got {np.shape(state[k])}"
             for k in own if k in state and np.shape(state[k]) != own[k].shape]
    problems = ([f"missing keys {missing}"] if missing else []) \
        + ([f"unexpected keys {unexpected}"] if unexpected else []) \
        + ([f"wrong shapes ({'; '.join(wrong)})"] if wrong else [])
    if problems:
        raise ValueError("state dict does not fit: " + ", ".join(problems))
    for key, tensor in own.items():
        tensor.data[...] = np.asarray(state[key], dtype=tensor.dtype)
