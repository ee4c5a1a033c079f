"""Reverse-mode automatic differentiation over NumPy arrays.

A `Tensor` wraps an ndarray. Every primitive below computes its output array and
defines, right beside it, a vector-Jacobian product `vjp(g)` that maps the gradient
of the output to one gradient per input (micrograd's layout). `op()`
links the result into the graph; `Tensor.backward()` visits the graph in reverse
topological order, found iteratively (an unrolled spiking network is thousands of
nodes deep), and *accumulates* (`+=`) each vjp into its input's `.grad`: a node
used twice, like a weight reused at every timestep, gets both contributions.

Two traps are handled in exactly one place each:
- broadcasting: `unbroadcast()` sums a gradient back to its input's shape;
- dtype: a Python scalar is lifted to the dtype of the tensor it meets (`lift()`),
  so float32 stays float32 (a 0-d float64 array would upcast everything).

An op whose backward is written by hand (the fused spiking layer of lif.py) is
registered the same way as the primitives: compute the output, write its vjp, call
`op(out, parents, vjp)`.
"""

from contextlib import contextmanager

import numpy as np

_grad_enabled = True


@contextmanager
def no_grad():
    """Build no graph inside the block (target networks, acting, evaluation)."""
    global _grad_enabled
    previous, _grad_enabled = _grad_enabled, False
    try:
        yield
    finally:
        _grad_enabled = previous


class Tensor:
    """An ndarray with an optional gradient and the op that produced it."""

    __slots__ = ("data", "grad", "requires_grad", "_parents", "_vjp")
    __array_priority__ = 1000  # ndarray (op) Tensor defers to Tensor's reflected op

    def __init__(self, data, requires_grad=False):
        data = np.asarray(data)
        if data.dtype.kind != "f":
            data = data.astype(np.float64)
        self.data = data
        self.grad = None
        self.requires_grad = bool(requires_grad)
        self._parents = ()
        self._vjp = None

    shape = property(lambda self: self.data.shape)
    ndim = property(lambda self: self.data.ndim)
    dtype = property(lambda self: self.data.dtype)

    def __repr__(self):
        return f"Tensor({self.data!r}, requires_grad={self.requires_grad})"

    def numpy(self):
        return self.data

    def backward(self, grad=None):
        """Accumulate d(self)/d(leaf) into every tensor of the graph that requires grad.

        `grad` defaults to 1 for a scalar output; pass the upstream gradient otherwise.
        """
        if grad is None:
            if self.data.size != 1:
                raise ValueError(f"backward() of a non-scalar tensor of shape {self.shape} needs grad")
            grad = np.ones_like(self.data)
        grad = np.asarray(grad, dtype=self.data.dtype)
        if grad.shape != self.shape:
            raise ValueError(f"grad shape {grad.shape} does not match tensor shape {self.shape}")
        order = _topological_order(self)
        self.grad = grad if self.grad is None else self.grad + grad
        for node in reversed(order):
            if node._vjp is None or node.grad is None:
                continue
            for parent, g in zip(node._parents, node._vjp(node.grad)):
                if g is None or not parent.requires_grad:
                    continue
                parent.grad = g if parent.grad is None else parent.grad + g

    # operators; Python scalars and arrays are lifted to tensors of our dtype
    def __add__(self, other): return add(self, lift(other, self))
    def __radd__(self, other): return add(lift(other, self), self)
    def __sub__(self, other): return sub(self, lift(other, self))
    def __rsub__(self, other): return sub(lift(other, self), self)
    def __mul__(self, other): return mul(self, lift(other, self))
    def __rmul__(self, other): return mul(lift(other, self), self)
    def __truediv__(self, other): return div(self, lift(other, self))
    def __rtruediv__(self, other): return div(lift(other, self), self)
    def __matmul__(self, other): return matmul(self, lift(other, self))
    def __rmatmul__(self, other): return matmul(lift(other, self), self)
    def __neg__(self): return neg(self)
    def __pow__(self, k): return power(self, k)
    def __getitem__(self, index): return getitem(self, index)

    def sum(self, axis=None, keepdims=False): return sum_(self, axis, keepdims)
    def mean(self, axis=None, keepdims=False): return mean(self, axis, keepdims)
    def relu(self): return relu(self)
    def tanh(self): return tanh(self)
    def sigmoid(self): return sigmoid(self)
    def exp(self): return exp(self)
    def log(self): return log(self)
    def reshape(self, *shape): return reshape(self, shape[0] if len(shape) == 1 else shape)


def lift(x, like):
    """`x` as a Tensor; non-tensors take `like`'s dtype (no silent float64 upcast)."""
    if isinstance(x, Tensor):
        return x
    return Tensor(np.asarray(x, dtype=like.data.dtype))


def op(out, parents, vjp):
    """Wrap the array `out` computed from `parents`; `vjp(g)` returns one gradient
    (or None) per parent. This is how every op, built-in or hand-written, joins the graph."""
    result = Tensor(out)
    if _grad_enabled and any(p.requires_grad for p in parents):
        result.requires_grad = True
        result._parents = tuple(parents)
        result._vjp = vjp
    return result


def _topological_order(root):
    """Nodes reachable from `root`, every node after its parents. Iterative DFS."""
    order, seen = [], {id(root)}
    stack = [(root, iter(root._parents))]
    while stack:
        node, parents = stack[-1]
        for parent in parents:
            if id(parent) not in seen and parent.requires_grad:
                seen.add(id(parent))
                stack.append((parent, iter(parent._parents)))
                break
        else:
            stack.pop()
            order.append(node)
    return order


def unbroadcast(grad, shape):
    """Sum `grad` over the axes that broadcasting added or stretched to reach `shape`."""
    if grad.shape == shape:
        return grad
    grad = grad.sum(axis=tuple(range(grad.ndim - len(shape)))) if grad.ndim > len(shape) else grad
    stretched = tuple(i for i, n in enumerate(shape) if n == 1 and grad.shape[i] != 1)
    return grad.sum(axis=stretched, keepdims=True) if stretched else grad


# ---- elementwise binary ops ------------------------------------------------

def add(a, b):
    def vjp(g):
        return unbroadcast(g, a.shape), unbroadcast(g, b.shape)
    return op(a.data + b.data, (a, b), vjp)


def sub(a, b):
    def vjp(g):
        return unbroadcast(g, a.shape), unbroadcast(-g, b.shape)
    return op(a.data - b.data, (a, b), vjp)


def mul(a, b):
    def vjp(g):
        return unbroadcast(g * b.data, a.shape), unbroadcast(g * a.data, b.shape)
    return op(a.data * b.data, (a, b), vjp)


def div(a, b):
    out = a.data / b.data

    def vjp(g):
        ga = g / b.data
        return unbroadcast(ga, a.shape), unbroadcast(-ga * out, b.shape)
    return op(out, (a, b), vjp)


def matmul(a, b):
    """a @ b for 1-D, 2-D or batched operands (np.matmul's rules)."""
    a2 = a.data[None, :] if a.ndim == 1 else a.data  # promote vectors as np.matmul does
    b2 = b.data[:, None] if b.ndim == 1 else b.data
    out2 = a2 @ b2
    # the same product, in np.matmul's output shape (a vector operand drops its axis)
    out = out2 if a.ndim >= 2 and b.ndim >= 2 else np.matmul(a.data, b.data)

    def vjp(g):  # each side only if it is wanted: a critic's input needs no gradient
        g2 = g.reshape(out2.shape)
        ga = gb = None
        if a.requires_grad:
            ga = unbroadcast(g2 @ np.swapaxes(b2, -1, -2), a2.shape).reshape(a.shape)
        if b.requires_grad:
            gb = unbroadcast(np.swapaxes(a2, -1, -2) @ g2, b2.shape).reshape(b.shape)
        return ga, gb
    return op(out, (a, b), vjp)


# ---- unary ops ---------------------------------------------------------------

def neg(a):
    return op(-a.data, (a,), lambda g: (-g,))


def power(a, k):
    """a ** k for a constant exponent k."""
    if isinstance(k, Tensor):
        raise TypeError("power: the exponent must be a constant, not a Tensor")
    k = float(k)
    return op(a.data ** k, (a,), lambda g: (g * k * a.data ** (k - 1),))


def relu(a):
    return op(np.maximum(a.data, 0), (a,), lambda g: (g * (a.data > 0),))


def tanh(a):
    out = np.tanh(a.data)
    return op(out, (a,), lambda g: (g * (1 - out * out),))


def sigmoid(a):
    out = 1 / (1 + np.exp(-a.data))
    return op(out, (a,), lambda g: (g * out * (1 - out),))


def exp(a):
    out = np.exp(a.data)
    return op(out, (a,), lambda g: (g * out,))


def log(a):
    return op(np.log(a.data), (a,), lambda g: (g / a.data,))


# ---- shape ops -------------------------------------------------------------

def sum_(a, axis=None, keepdims=False):
    def vjp(g):
        if axis is not None and not keepdims:
            g = np.expand_dims(g, axis)
        return (np.broadcast_to(g, a.shape).copy(),)
    return op(np.asarray(a.data.sum(axis=axis, keepdims=keepdims)), (a,), vjp)


def mean(a, axis=None, keepdims=False):
    """Derived: sum / count, so it needs no backward of its own."""
    axes = range(a.ndim) if axis is None else np.atleast_1d(axis)
    count = int(np.prod([a.shape[i] for i in axes]))
    return sum_(a, axis, keepdims) * (1.0 / count)


def reshape(a, shape):
    return op(a.data.reshape(shape), (a,), lambda g: (g.reshape(a.shape),))


def getitem(a, index):
    parts = index if isinstance(index, tuple) else (index,)
    basic = all(isinstance(i, (slice, int, type(None), type(Ellipsis))) for i in parts)

    def vjp(g):
        grad = np.zeros_like(a.data)
        if basic:
            grad[index] = g            # a basic slice selects every element at most once
        else:
            np.add.at(grad, index, g)  # fancy indices may repeat: add.at accumulates
        return (grad,)
    return op(a.data[index], (a,), vjp)


def concat(tensors, axis=0):
    """Join tensors along an existing axis (np.concatenate)."""
    tensors = [t if isinstance(t, Tensor) else Tensor(t) for t in tensors]
    if not tensors:
        raise ValueError("concat needs at least one tensor")
    out = np.concatenate([t.data for t in tensors], axis=axis)
    splits = np.cumsum([t.shape[axis] for t in tensors])[:-1]

    def vjp(g):
        return tuple(np.split(g, splits, axis=axis))
    return op(out, tensors, vjp)
