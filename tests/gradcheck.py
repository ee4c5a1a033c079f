"""Float64 central-difference gradient checks shared by the test files."""

import numpy as np

from snnrl.autograd import Tensor


def numeric_grad(f, x, eps=1e-6):
    """d f(x) / dx by central differences, f scalar-valued; x is perturbed in place."""
    grad = np.zeros_like(x)
    it = np.nditer(x, flags=["multi_index"])
    for _ in it:
        i = it.multi_index
        old = x[i]
        x[i] = old + eps
        hi = f()
        x[i] = old - eps
        lo = f()
        x[i] = old
        grad[i] = (hi - lo) / (2 * eps)
    return grad


def check_grad(fn, *arrays, seed=0, atol=1e-6, rtol=1e-5):
    """Compare autograd's gradient of sum(w * fn(*inputs)) with central differences.

    `arrays` are float64 inputs; w is a fixed random weighting so every output
    element's gradient counts, not just their sum.
    """
    inputs = [Tensor(np.array(a, dtype=np.float64), requires_grad=True) for a in arrays]
    out = fn(*inputs)
    w = np.random.default_rng(seed).standard_normal(out.shape)
    (out * Tensor(w)).sum().backward()

    def value():
        return float((fn(*[Tensor(t.data) for t in inputs]).data * w).sum())

    for k, t in enumerate(inputs):
        expected = numeric_grad(value, t.data)
        assert t.grad is not None, f"input {k} got no gradient"
        assert t.grad.shape == t.data.shape, f"input {k}: grad shape {t.grad.shape} != {t.data.shape}"
        np.testing.assert_allclose(t.grad, expected, atol=atol, rtol=rtol, err_msg=f"input {k}")
