"""Dense layers and MLPs: the deep critic and the classical DDPG actor (design §5).

Weights are stored (in, out) so a batch multiplies as `x @ W + b`, and start from
PyTorch's default uniform init U(-1/sqrt(in), 1/sqrt(in)) for weight and bias
(what Tang et al.'s and Lillicrap et al.'s code ran with).

`MLP(..., fused=False)` composes the network from autograd primitives, three nodes per
layer (matmul, add, relu): the readable reference. The same ReLU MLP, fused for speed,
runs as ONE op of the autograd graph (`relu_mlp()`, at the end of the file, its backward
written out beside its forward, as lif.stbp() is for the spiking actor) without those
nodes and their temporaries; the tests check it against the composed one, bit for bit.
"""

import numpy as np

from snnrl.autograd import Tensor, concat, op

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
    ReLU hidden layers run as the fused op relu_mlp(); `fused=False`, or another
    activation, composes the network from autograd primitives.
    """

    def __init__(self, sizes, activation="relu", out_activation=None, rng=None, dtype=np.float32,
                 fused=True):
        for name in (activation, out_activation):
            if name not in ACTIVATIONS:
                raise ValueError(f"unknown activation {name!r}; valid: {sorted(map(str, ACTIVATIONS))}")
        if len(sizes) < 2:
            raise ValueError(f"MLP needs at least an input and an output size, got {sizes}")
        rng = np.random.default_rng() if rng is None else rng
        self.sizes = tuple(int(n) for n in sizes)
        self.layers = [Linear(a, b, rng, dtype) for a, b in zip(self.sizes[:-1], self.sizes[1:])]
        self.activation, self.out_activation = ACTIVATIONS[activation], ACTIVATIONS[out_activation]
        self.fused = fused and activation == "relu"
        self.preactivation = None

    def __call__(self, *inputs):
        """Forward; several inputs (e.g. obs and action for the critic) are concatenated."""
        x = inputs[0] if len(inputs) == 1 else concat(inputs, axis=-1)
        x = x if isinstance(x, Tensor) else Tensor(np.asarray(x, dtype=self.layers[0].weight.dtype))
        if not self.fused:
            for layer in self.layers[:-1]:
                x = self.activation(layer(x))
            self.preactivation = self.layers[-1](x)
        else:
            self.preactivation = relu_mlp(x, self.parameters())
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


# ---- the same, fused for speed -----------------------------------------------------

def relu_mlp(x, params):
    """Fused op: z = h_L W_L + b_L with h_0 = x and h_{l+1} = relu(h_l W_l + b_l), for
    params [W_0, b_0, W_1, b_1, ...]; the last layer has no activation (the pre-activation).

    Each line does what the composed network's node does (the same numpy call on the same
    operands), so both give the same bits; what is saved is the graph's nodes and arrays.
    """
    hidden, out = relu_mlp_forward(x.data, params)

    def vjp(g):
        dx, grads = relu_mlp_backward(g, hidden, params, [p.requires_grad for p in params], x.requires_grad)
        return [dx] + grads                                # dL/dx, dL/dW_0, dL/db_0, ...
    return op(out, [x] + list(params), vjp)


def relu_mlp_forward(x, params):
    """(h_0 .. h_L, z_L) of relu_mlp() for the array x: each layer's input, and the output."""
    weights, biases = [p.data for p in params[0::2]], [p.data for p in params[1::2]]
    hidden = [x]                                         # h_0 .. h_L, the inputs of each layer
    for W, b in zip(weights[:-1], biases[:-1]):
        z = hidden[-1] @ W
        z += b                                           # z_l = h_l W_l + b_l
        hidden.append(np.maximum(z, 0, out=z))           # h_{l+1} = relu(z_l), in place
    out = hidden[-1] @ weights[-1]
    out += biases[-1]                                    # z_L = h_L W_L + b_L
    return hidden, out


def relu_mlp_backward(g, hidden, params, wanted, input_grad):
    """(dL/dx or None, [dL/dW_0, dL/db_0, ...]) of relu_mlp() from g = dL/dz_L and its
    forward's `hidden`; a parameter's gradient only where `wanted` (one bool per parameter)."""
    grads = [None] * len(params)
    for l in reversed(range(len(params) // 2)):
        W, h = params[2 * l].data, hidden[l]
        if wanted[2 * l]:
            grads[2 * l] = h.T @ g                       # dL/dW_l = h_l^T dL/dz_l
        if wanted[2 * l + 1]:
            grads[2 * l + 1] = g.sum(axis=0)             # dL/db_l = sum over the batch
        if l == 0 and not input_grad:
            return None, grads
        # dL/dh_l = dL/dz_l W_l^T; an inner size of 1 (a critic's Q) is an outer product,
        # which a broadcast multiply does exactly, 4x faster than the matrix product
        g = g * W.T if g.shape[1] == 1 else g @ W.T
        if l > 0:                                        # (g is new here: in place)
            np.multiply(g, h > 0, out=g)                 # dL/dz_{l-1} = dL/dh_l relu'(z_{l-1})
    return g, grads
