"""The spiking actor: LIF neurons, spike encoders, and STBP with a rectangular surrogate.

The paper (§3) trains an actor of leaky integrate-and-fire neurons with STBP
(Wu et al. 2018) and a rectangular pseudo-gradient; the constants it leaves open come
from the code of Tang et al. 2020 (SDDPG), which it builds on (design §1). Per layer l
and timestep t = 1..T, with o^0_t the input spikes:

    c_t = 0.5 c_{t-1} + o^{l-1}_t W + b             current, bias injected every step
    v_t = 0.75 v_{t-1} (1 - o_{t-1}) + c_t          voltage, hard reset by the last spike
    o_t = H(v_t - V_th),  V_th = 0.5                spike
    dH/dv ~= 1/(2a) if |v_t - V_th| < a else 0       rectangular surrogate, a = 0.5

States start at zero on every call. The output layer's spike count over T steps is the
action (rate decoding, 2 count/T - 1), or feeds a learned linear readout per action
(population decoding, PopSAN: Tang et al., CoRL 2020).

The file reads in that order: the constants and the surrogate, the encoders, then the
network as the equations above say it, step by step from autograd primitives
(`spike()`, `run_composed()`: the reference, whose gradient autograd derives). Then the
same network, fused for speed: ONE op of the autograd graph (`stbp()`) that runs layer
by layer, so each layer's synaptic input for all T steps is one matmul
(`lif_forward()`), with the STBP recursion written out as its backward
(`lif_backward()`). The tests check the fused op against the composed network.
"""

import numpy as np

from snnrl.autograd import Tensor, concat, op
from snnrl.nets import Linear, load_named, named_parameters

CURRENT_DECAY = 0.5      # alpha: c_t = alpha c_{t-1} + I_t            (Tang et al. 2020)
VOLTAGE_DECAY = 0.75     # beta:  v_t = beta v_{t-1} (1 - o_{t-1}) + c_t
V_TH = 0.5               # firing threshold
SURROGATE_HALF_WIDTH = 0.5                      # a: the rectangle spans |v - V_th| < a
SURROGATE_SCALE = 1.0 / (2 * SURROGATE_HALF_WIDTH)  # 1/(2a) = 1: the rectangle's height
OUTPUT_BIAS_INIT = V_TH * (1 - CURRENT_DECAY)  # constant drive b: c_t -> b / (1 - alpha) = V_th
ENCODINGS = ("bernoulli", "deterministic")
DECODINGS = ("rate", "population")


def surrogate(voltage):
    """dH/dv ~= 1/(2a) on |v - V_th| < a, else 0 (the rectangle of STBP, Wu et al. 2018)."""
    window = np.abs(voltage - V_TH) < SURROGATE_HALF_WIDTH
    return window.astype(voltage.dtype) * SURROGATE_SCALE


# ---- encoders ----------------------------------------------------------------

def split_signed(obs):
    """Each value x in [-1, 1] becomes two firing probabilities (max(x, 0), max(-x, 0))."""
    x = np.clip(obs, -1.0, 1.0)
    return np.concatenate([np.maximum(x, 0), np.maximum(-x, 0)], axis=-1)


def encode_bernoulli(obs, timesteps, rng, dtype=np.float32):
    """Spikes [T, B, 2 n]: each neuron fires at each step with its probability (Tang et al.)."""
    p = split_signed(obs)
    return (rng.random((timesteps,) + p.shape) < p).astype(dtype)


def encode_deterministic(obs, timesteps, dtype=np.float32):
    """A regular train [T, B, 2 n]: an integrate-and-fire encoder per input neuron.

    u_t = 1/2 + t p accumulates the probability p and the neuron fires whenever u_t
    crosses an integer, so it fires floor(p T + 1/2) times (round, halves up), evenly
    spaced (PopSAN's deterministic encoder, started half-way to threshold). The phase of the train
    follows p too: T = 5 gives 14 distinct trains instead of 6 counts.
    """
    p = split_signed(obs)
    t = np.arange(timesteps + 1).reshape((-1,) + (1,) * p.ndim)
    crossed = np.floor(0.5 + t * p + 1e-6)  # +1e-6: t p lands on halves up to rounding
    return np.diff(crossed, axis=0).astype(dtype)


# ---- the network, composed from autograd primitives (the reference) -------------

def spike(v, ramp=False):
    """Autograd primitive o = H(v - V_th) with the rectangular surrogate as its backward."""
    if ramp:
        out = np.clip((v.data - V_TH + SURROGATE_HALF_WIDTH) * SURROGATE_SCALE, 0, 1)
    else:
        out = (v.data > V_TH).astype(v.dtype)
    return op(out, (v,), lambda g: (g * surrogate(v.data),))


def activity_weights(params, timesteps):
    """Per hidden layer, the synaptic operations one spike of it causes (the next layer's
    width) over the dense count sum_l T n_l fan_out_l: the weights of stbp()'s activity."""
    widths = [W.shape[1] for W in params[0::2]]
    fan_outs = widths[1:]
    dense = timesteps * sum(n * f for n, f in zip(widths[:-1], fan_outs))
    return [f / dense for f in fan_outs]


def run_composed(spikes, params, detach_reset=False, ramp=False, with_voltage=False, record=None,
                 with_activity=False):
    """The rate [B, n_out] (and, `with_voltage`, the mean voltage - V_th; `with_activity`,
    the hidden layers' activity) of the LIF layers with parameters [W_0, b_0, W_1, b_1, ...]
    for input spikes [T, B, n_in], step by step from autograd primitives: slow, the
    reference that stbp() below is checked against. `record`, a list, receives each
    layer's spike arrays [T, B, n], as stbp()'s does."""
    x_t = [Tensor(s) for s in spikes]
    layer_spikes = [np.asarray(spikes)]
    T = len(x_t)
    weights, activity = activity_weights(params, T), 0.0
    for layer, (W, b) in enumerate(zip(params[0::2], params[1::2])):
        c = v = o = Tensor(np.zeros((spikes.shape[1], W.shape[1]), W.dtype))
        out_t, v_sum = [], 0.0
        for x in x_t:
            c = c * CURRENT_DECAY + x @ W + b                   # c_t = 0.5 c_{t-1} + x_t W + b
            not_fired = 1 - (Tensor(o.data) if detach_reset else o)
            v = v * VOLTAGE_DECAY * not_fired + c               # v_t = 0.75 v_{t-1} (1 - o_{t-1}) + c_t
            o = spike(v, ramp)                                  # o_t = H(v_t - V_th)
            out_t.append(o)
            v_sum = v + v_sum
        x_t = out_t
        layer_spikes.append(np.stack([o.data for o in out_t]))
        if layer < len(weights):   # a hidden layer: each spike costs fan_out synaptic operations
            for o in out_t:
                activity = o.sum(axis=1, keepdims=True) * weights[layer] + activity
    if record is not None:
        record[:] = layer_spikes
    total = x_t[0]
    for o in x_t[1:]:
        total = total + o
    outputs = [total * (1.0 / T)]
    if with_voltage:
        outputs.append(v_sum * (1.0 / T) - V_TH)
    if with_activity:
        outputs.append(activity)
    return concat(outputs, axis=1) if len(outputs) > 1 else outputs[0]


# ---- the same, fused for speed: one LIF layer over T steps, its STBP backward ------

def lif_forward(current, ramp=False):
    """Voltages and spikes [T, B, n] of a LIF layer driven by input currents I_t = o_t W + b.

    `ramp=True` replaces the Heaviside spike by its surrogate's antiderivative
    clip((v - V_th + a) / (2a), 0, 1), a forward whose exact derivative is the rectangle:
    the gradient check runs it against finite differences.
    """
    voltage, spikes = np.empty_like(current), np.empty_like(current)
    c = np.zeros_like(current[0])
    not_fired = np.empty_like(c)
    for t in range(current.shape[0]):   # written straight into the outputs: no per-step copies
        c *= CURRENT_DECAY
        c += current[t]                  # c_t = 0.5 c_{t-1} + x_t W + b
        v = voltage[t]
        if t == 0:
            v[...] = 0.0                 # no step before: v_{t-1} = o_{t-1} = 0
        else:
            np.multiply(voltage[t - 1], VOLTAGE_DECAY, out=v)
            np.subtract(1, spikes[t - 1], out=not_fired)
            v *= not_fired
        v += c                           # v_t = 0.75 v_{t-1} (1 - o_{t-1}) + c_t
        if ramp:
            np.clip((v - V_TH + SURROGATE_HALF_WIDTH) * SURROGATE_SCALE, 0, 1, out=spikes[t])
        else:
            np.greater(v, V_TH, out=spikes[t])   # o_t = H(v_t - V_th), as 0.0 / 1.0
    return voltage, spikes


def lif_backward(grad_spikes, voltage, spikes, detach_reset=False, grad_voltage=None):
    """STBP through time for one layer: dL/dI_t from g_t = dL/do_t|spatial (from above).

    Backwards from t = T, with dL/dv_{T+1} = dL/dc_{T+1} = 0 (Wu et al. 2018, Eq. 6-7),
    h_t = dH/dv(v_t) the surrogate:
        dL/do_t = g_t - beta v_t dL/dv_{t+1}                   (o_t resets v_{t+1})
        dL/dv_t = dL/do_t h_t + beta (1 - o_t) dL/dv_{t+1}
        dL/dc_t = dL/dv_t + alpha dL/dc_{t+1}
        dL/dI_t = dL/dc_t
    The first line folds into the second: dL/dv_t = g_t h_t + k_t dL/dv_{t+1}, with
    k_t = beta (1 - o_t - v_t h_t) the total dv_{t+1}/dv_t. `detach_reset=True` treats
    the reset factor (1 - o_t) as a constant (snntorch/norse): k_t = beta (1 - o_t).
    `grad_voltage` [B, n], if given, is a direct dL/dv_t added at every step (a loss on
    the mean voltage, see stbp()).
    """
    T = grad_spikes.shape[0]
    grad_current = np.empty_like(grad_spikes)
    dv = np.zeros_like(grad_spikes[0])   # dL/dv_{t+1}
    h, k, gh = np.empty_like(dv), np.empty_like(dv), np.empty_like(dv)
    for t in reversed(range(T)):   # in place, one step's arrays in cache
        np.subtract(voltage[t], V_TH, out=h)
        np.abs(h, out=h)
        np.less(h, SURROGATE_HALF_WIDTH, out=h)       # h_t = 1/(2a) on |v_t - V_th| < a
        if SURROGATE_SCALE != 1.0:                    # (the height is 1 for a = 0.5)
            h *= SURROGATE_SCALE
        np.subtract(1, spikes[t], out=k)              # k_t = 1 - o_t
        if not detach_reset:
            np.multiply(voltage[t], h, out=gh)
            k -= gh                                   #       - v_t h_t (through the reset)
        k *= VOLTAGE_DECAY                            #       times beta
        np.multiply(grad_spikes[t], h, out=gh)
        dv *= k
        dv += gh                                      # dL/dv_t = g_t h_t + k_t dL/dv_{t+1}
        if grad_voltage is not None:
            dv += grad_voltage                        #          + dL/dv_t|direct
        dc = grad_current[t]                          # dL/dI_t = dL/dc_t, so written there
        if t == T - 1:
            np.add(dv, 0.0, out=dc)                   # dL/dc_{T+1} = 0: dv + 0 (= 0 + dv)
        else:
            np.multiply(grad_current[t + 1], CURRENT_DECAY, out=dc)
            dc += dv                                  # dL/dc_t = dL/dv_t + alpha dL/dc_{t+1}
    return grad_current


def stbp(spikes, params, detach_reset=False, ramp=False, record=None, with_voltage=False,
         with_activity=False):
    """Fused op: the firing rate [B, n_out] of the last layer, count / T, for input spikes
    [T, B, n_in] through the LIF layers with parameters [W_0, b_0, W_1, b_1, ...].
    `with_voltage=True` appends the last layer's mean voltage over T minus V_th, so
    [B, 2 n_out]: the "pre-activation" whose saturation (a silent or always-firing output
    neuron, out of the surrogate window) stops the gradient, as a tanh's does.
    `with_activity=True` appends one column: the synaptic operations the hidden layers'
    spikes cause, over their dense count (activity_weights()), which a loss can penalise
    (a rate regulariser, design §9); its gradient adds a constant to each hidden dL/do_t.

    Forward layer by layer (each layer's input for all T steps is one matmul); the vjp
    runs lif_backward() top-down, with the spatial gradient dL/do^{l-1} = dL/dI W^T and
    the weight gradient dL/dW = sum_t o^{l-1}_t^T dL/dI_t, also one matmul each.
    `record`, a list, receives each layer's spike arrays (for the energy accounting).
    """
    T, B = spikes.shape[:2]
    inputs, voltages, outputs = [], [], []
    x = spikes
    for W, b in zip(params[0::2], params[1::2]):
        current = (x.reshape(T * B, -1) @ W.data).reshape(T, B, -1)
        current += b.data                                  # I_t = o^{l-1}_t W + b
        v, o = lif_forward(current, ramp)
        inputs.append(x)
        voltages.append(v)
        outputs.append(o)
        x = o
    if record is not None:
        record[:] = [spikes] + outputs
    out = x.sum(axis=0) * (1.0 / T)                          # rate = count / T
    n_out = out.shape[1]
    columns = [out]
    if with_voltage:
        columns.append(voltages[-1].mean(axis=0) - V_TH)
    weights = activity_weights(params, T)
    if with_activity:   # sum_l w_l sum_t sum_i o^l_t,i over the hidden layers
        activity = sum(o.sum(axis=(0, 2)) * w for o, w in zip(outputs, weights))
        columns.append(np.asarray(activity, out.dtype).reshape(B, 1))
    out = np.concatenate(columns, axis=1) if len(columns) > 1 else out

    def vjp(g):
        grads = [None] * len(params)
        grad_spikes = np.broadcast_to(g[:, :n_out] * (1.0 / T), x.shape)   # d rate / d o_t = 1/T
        grad_voltage = g[:, n_out:2 * n_out] * (1.0 / T) if with_voltage else None  # d mean v / d v_t
        g_activity = g[:, -1:] if with_activity and g[:, -1].any() else None   # unused: no pass
        for l in reversed(range(len(voltages))):
            W = params[2 * l].data
            grad_current = lif_backward(grad_spikes, voltages[l], outputs[l], detach_reset,
                                        grad_voltage if l == len(voltages) - 1 else None)
            flat = grad_current.reshape(T * B, -1)
            grads[2 * l] = inputs[l].reshape(T * B, -1).T @ flat     # dL/dW = sum_t o_t^T dL/dI_t
            grads[2 * l + 1] = flat.sum(axis=0)                      # dL/db = sum_t dL/dI_t
            if l > 0:
                grad_spikes = (flat @ W.T).reshape(inputs[l].shape)  # dL/do^{l-1}_t, spatial
                if g_activity is not None:                           # + d activity / d o^{l-1}_t
                    grad_spikes += g_activity * weights[l - 1]
        return grads
    return op(out, params, vjp)


# ---- the actor -------------------------------------------------------------------

class SpikingActor:
    """Observations -> spikes -> LIF layers -> actions in [-1, 1] (design §5, §10).

    obs_dim, act_dim: sizes; hidden: LIF layer widths (Tang et al. used 256-256-256);
    timesteps: T; encoding: "bernoulli" (Tang et al.; spikes drawn from `rng`) or
    "deterministic" (a regular train); decoding: "rate" (action = 2 count/T - 1, T + 1
    levels) or "population" (`population` output neurons per action and a learned
    linear readout with tanh, PopSAN); detach_reset: treat (1 - o) as a constant in the
    backward (snntorch/norse) instead of differentiating through it (STBP, PopSAN).
    """

    def __init__(self, obs_dim, act_dim, hidden=(256, 256), timesteps=5, encoding="bernoulli",
                 rng=None, decoding="rate", population=10, detach_reset=False, dtype=np.float32):
        if encoding not in ENCODINGS:
            raise ValueError(f"unknown encoding {encoding!r}; valid: {', '.join(ENCODINGS)}")
        if decoding not in DECODINGS:
            raise ValueError(f"unknown decoding {decoding!r}; valid: {', '.join(DECODINGS)}")
        if int(timesteps) < 1:
            raise ValueError(f"timesteps must be >= 1, got {timesteps}")
        self.obs_dim, self.act_dim, self.timesteps = int(obs_dim), int(act_dim), int(timesteps)
        self.hidden, self.encoding, self.decoding = tuple(hidden), encoding, decoding
        self.population = int(population) if decoding == "population" else 1
        self.detach_reset, self.dtype = detach_reset, dtype
        self.rng = np.random.default_rng() if rng is None else rng
        sizes = (2 * self.obs_dim,) + self.hidden + (self.act_dim * self.population,)
        self.layers = [Linear(a, b, self.rng, dtype) for a, b in zip(sizes[:-1], sizes[1:])]
        # Output neurons start at the threshold, as a tanh actor starts at 0: with the
        # default init they never fire (every action -1) and sit out of the surrogate window.
        self.layers[-1].bias.data[:] = OUTPUT_BIAS_INIT
        if decoding == "population":
            bound = 1.0 / np.sqrt(self.population)  # as nn.Linear(population, 1) per action
            shape = (self.act_dim, self.population)
            self.decoder_weight = Tensor(self.rng.uniform(-bound, bound, shape).astype(dtype), True)
            self.decoder_bias = Tensor(self.rng.uniform(-bound, bound, self.act_dim).astype(dtype), True)
        self.last_spikes = []  # each layer's spikes [T, B, n] of the last call, input first
        self.preactivation = None  # last call: rate, output mean voltage - V_th; population, pre-tanh
        self.activity = None  # last call: [B, 1] hidden synaptic operations over their dense count

    def encode(self, obs):
        """Observations [B, obs_dim] in [-1, 1] -> input spikes [T, B, 2 obs_dim]."""
        obs = np.asarray(obs, dtype=self.dtype)
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"obs must have shape [B, {self.obs_dim}], got {obs.shape}")
        if self.encoding == "bernoulli":
            return encode_bernoulli(obs, self.timesteps, self.rng, self.dtype)
        return encode_deterministic(obs, self.timesteps, self.dtype)

    def run(self, spikes, fused=True):
        """Input spikes [T, B, n_in] -> actions Tensor [B, act_dim] in [-1, 1]."""
        spikes = np.asarray(spikes, dtype=self.dtype)
        expected = (self.timesteps, 2 * self.obs_dim)
        if spikes.ndim != 3 or (spikes.shape[0], spikes.shape[2]) != expected:
            raise ValueError(f"spikes must have shape [{expected[0]}, B, {expected[1]}], got {spikes.shape}")
        params = [p for layer in self.layers for p in layer.parameters()]
        rate_only = self.decoding == "population"
        if fused:
            out = stbp(spikes, params, self.detach_reset, record=self.last_spikes,
                       with_voltage=not rate_only, with_activity=True)
        else:
            out = run_composed(spikes, params, self.detach_reset, with_voltage=not rate_only,
                               record=self.last_spikes, with_activity=True)
        n = self.act_dim * self.population
        self.activity = out[:, -1:]   # the hidden layers' synaptic operations / dense (stbp)
        if self.decoding == "rate":
            # the output neurons' mean voltage - V_th plays the pre-activation: kept near
            # the surrogate window by DDPG's preact_penalty, a silent neuron stays trainable
            self.preactivation = out[:, n:2 * n]
            return out[:, :n] * 2.0 - 1.0                      # action = 2 count/T - 1
        groups = out[:, :n].reshape(-1, self.act_dim, self.population)
        self.preactivation = (groups * self.decoder_weight).sum(axis=-1) + self.decoder_bias
        return self.preactivation.tanh()                       # PopSAN's readout

    def __call__(self, obs):
        return self.run(self.encode(obs))

    def spike_counts(self):
        """Spikes per sample of each layer in the last call [n_layers + 1 arrays of (B, n)]."""
        return [s.sum(axis=0) for s in self.last_spikes]

    def state_dict(self):
        named = named_parameters(self.layers)
        if self.decoding == "population":
            named["decoder.weight"], named["decoder.bias"] = self.decoder_weight, self.decoder_bias
        return named

    def parameters(self):
        return list(self.state_dict().values())

    def load_state_dict(self, state):
        load_named(self.state_dict(), state)
