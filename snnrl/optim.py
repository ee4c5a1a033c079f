"""Adam (Kingma & Ba 2015, Algorithm 1) with bias correction, in place on the parameters.

`adam_step()` is Algorithm 1 for one tensor, one line per formula: the reference. The same,
fused for speed: `Adam` keeps the parameters in one flat buffer (`flatten`: each tensor's
.data becomes a view into it), so one step is one set of numpy calls for all of them rather
than one per tensor (a critic has 6 tensors, and a step's ~12 calls per tensor cost as much
as their arithmetic), written with out= into scratch arrays; the tests check it against
adam_step(), bit for bit.
"""

import numpy as np


def adam_step(param, grad, m, v, t, lr=1e-3, betas=(0.9, 0.999), eps=1e-8):
    """Step t (from 1) of Algorithm 1 on one tensor: updates the arrays `param`, `m` and
    `v` in place, from the gradient `grad`."""
    b1, b2 = betas
    m *= b1
    m += grad * (1 - b1)                                    # m_t = b1 m_{t-1} + (1 - b1) g_t
    v *= b2
    v += grad * (1 - b2) * grad                             # v_t = b2 v_{t-1} + (1 - b2) g_t^2
    m_hat = m / (1.0 - b1 ** t)                             # m^_t = m_t / (1 - b1^t)
    v_hat = v / (1.0 - b2 ** t)                             # v^_t = v_t / (1 - b2^t)
    param -= m_hat * lr / (np.sqrt(v_hat) + eps)            # theta_t = theta_{t-1} - lr m^_t / (sqrt(v^_t) + eps)


# ---- the same, fused for speed: one flat buffer ------------------------------------------

def flatten(params):
    """One contiguous buffer holding the values of `params`; each tensor's .data becomes a
    view into it (its values unchanged), so an elementwise update of all of them is one call."""
    dtypes = {p.dtype for p in params}
    if len(dtypes) != 1:
        raise ValueError(f"flatten needs parameters of one dtype, got {sorted(map(str, dtypes))}")
    flat = np.concatenate([p.data.ravel() for p in params])
    for p, view in zip(params, views(flat, params)):
        p.data = view
    return flat


def views(flat, params):
    """Views into `flat` shaped like each of `params`, in the same layout as flatten()'s."""
    out, offset = [], 0
    for p in params:
        out.append(flat[offset:offset + p.data.size].reshape(p.shape))
        offset += p.data.size
    return out


class Adam:
    def __init__(self, params, lr=1e-3, betas=(0.9, 0.999), eps=1e-8):
        self.params = list(params)
        self.lr = float(lr)
        self.beta1, self.beta2 = float(betas[0]), float(betas[1])
        self.eps = float(eps)
        self.flat = flatten(self.params)     # the parameters' values, one buffer
        self.grad = np.zeros_like(self.flat)  # their gradients, gathered before a step
        self.m = np.zeros_like(self.flat)     # first-moment estimates
        self.v = np.zeros_like(self.flat)     # second-moment estimates
        self.t = 0
        # scratch arrays: step() allocates nothing (a hot path)
        self.scratch = (np.empty_like(self.flat), np.empty_like(self.flat))
        self.parts = [views(a, self.params) for a in (self.grad, self.m, self.v) + self.scratch]

    def zero_grad(self):
        for p in self.params:
            p.grad = None

    def step(self):
        """One update of every parameter that has a gradient. With all gradients present
        (always, in DDPG) that is one pass over the flat buffer; a parameter without one is
        left as it is, moments included, so then the pass runs tensor by tensor."""
        self.t += 1
        grads = [p.grad for p in self.params]
        if all(g is not None for g in grads):
            for view, g in zip(self.parts[0], grads):
                view[...] = g
            self._update(self.flat, self.grad, self.m, self.v, *self.scratch)
            return
        for p, g, m, v, a, b in zip(self.params, grads, *self.parts[1:]):
            if g is not None:
                self._update(p.data, g, m, v, a, b)

    def _update(self, theta, g, m, v, a, b):
        """Algorithm 1's formulas (in the comments) written with out= into the scratch
        arrays a and b, so nothing is allocated."""
        b1, b2 = self.beta1, self.beta2
        c1, c2 = 1.0 - b1 ** self.t, 1.0 - b2 ** self.t  # bias corrections
        np.multiply(g, 1 - b1, out=a)
        m *= b1
        m += a                              # m_t = b1 m_{t-1} + (1 - b1) g_t
        np.multiply(g, 1 - b2, out=a)
        a *= g
        v *= b2
        v += a                              # v_t = b2 v_{t-1} + (1 - b2) g_t^2
        # A bias correction that rounds to 1 in the parameters' dtype (float32: b1^t < 2^-25,
        # t >= 165; b2^t, t >= 17,321) divides by exactly 1, an identity: its pass is skipped.
        one = np.ones((), theta.dtype)
        if np.asarray(c2, theta.dtype) != one:
            np.divide(v, c2, out=a)         # v^_t = v_t / (1 - b2^t)
            np.sqrt(a, out=a)
        else:
            np.sqrt(v, out=a)
        a += self.eps                       # sqrt(v^_t) + eps
        if np.asarray(c1, theta.dtype) != one:
            np.divide(m, c1, out=b)         # m^_t = m_t / (1 - b1^t)
            b *= self.lr
        else:
            np.multiply(m, self.lr, out=b)
        b /= a
        theta -= b                          # theta_t = theta_{t-1} - lr m^_t / (sqrt(v^_t) + eps)
