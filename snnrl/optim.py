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

    def zero_grad(self):
        for p in self.params:
            p.grad = None

    def step(self):
        self.t += 1
        b1, b2 = self.beta1, self.beta2
        c1, c2 = 1.0 - b1 ** self.t, 1.0 - b2 ** self.t  # bias corrections
        for p, m, v in zip(self.params, self.m, self.v):
            if p.grad is None:
                continue
            g = p.grad
            m *= b1
            m += (1 - b1) * g                   # m_t = b1 m_{t-1} + (1 - b1) g_t
            v *= b2
            v += (1 - b2) * g * g               # v_t = b2 v_{t-1} + (1 - b2) g_t^2
            m_hat, v_hat = m / c1, v / c2       # m^_t = m_t / (1 - b1^t), v^_t likewise
            p.data -= self.lr * m_hat / (np.sqrt(v_hat) + self.eps)

    def state_dict(self):
        """Moments and step count, e.g. for a checkpoint."""
        return {"t": self.t, "m": [m.copy() for m in self.m], "v": [v.copy() for v in self.v]}
