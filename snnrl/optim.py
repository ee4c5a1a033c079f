"""Adam (Kingma & Ba 2015, Algorithm 1) with bias correction, in place on the parameters."""

import numpy as np


class Adam:
    def __init__(self, params, lr=1e-3, betas=(0.9, 0.999), eps=1e-8):
        self.params = list(params)
        self.lr = float(lr)
        self.beta1, self.beta2 = float(betas[0]), float(betas[1])
        self.eps = float(eps)
        self.m = [np.zeros_like(p.data) for p in self.params]  # first-moment estimates
        self.v = [np.zeros_like(p.data) for p in self.params]  # second-moment estimates
        self.t = 0
        # scratch arrays, one pair per parameter: step() allocates nothing (a hot path)
        self.scratch = [(np.empty_like(p.data), np.empty_like(p.data)) for p in self.params]

    def zero_grad(self):
        for p in self.params:
            p.grad = None

    def step(self):
        """One update of every parameter that has a gradient, Algorithm 1's formulas (in the
        comments) written with out= into the scratch arrays, so nothing is allocated."""
        self.t += 1
        b1, b2 = self.beta1, self.beta2
        c1, c2 = 1.0 - b1 ** self.t, 1.0 - b2 ** self.t  # bias corrections
        for p, m, v, (a, b) in zip(self.params, self.m, self.v, self.scratch):
            if p.grad is None:
                continue
            g = p.grad
            np.multiply(g, 1 - b1, out=a)
            m *= b1
            m += a                              # m_t = b1 m_{t-1} + (1 - b1) g_t
            np.multiply(g, 1 - b2, out=a)
            a *= g
            v *= b2
            v += a                              # v_t = b2 v_{t-1} + (1 - b2) g_t^2
            np.divide(v, c2, out=a)             # v^_t = v_t / (1 - b2^t)
            np.sqrt(a, out=a)
            a += self.eps                       # sqrt(v^_t) + eps
            np.divide(m, c1, out=b)             # m^_t = m_t / (1 - b1^t)
            b *= self.lr
            b /= a
            p.data -= b                         # theta_t = theta_{t-1} - lr m^_t / (sqrt(v^_t) + eps)
