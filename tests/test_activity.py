"""The spiking actor's activity (its hidden layers' synaptic operations over their dense
count, lif.stbp) and DDPG's spike_penalty on it: the rate regulariser of design §9."""

import numpy as np
import pytest
from gradcheck import numeric_grad
from test_lif import RampForward, random_network

from snnrl.autograd import Tensor
from snnrl.ddpg import DDPG, DDPGConfig, actor_loss, activity_cost
from snnrl.lif import SpikingActor, activity_weights, run_composed, stbp
from snnrl.results.energy import spiking_counts


def test_activity_is_the_hidden_synaptic_operations_over_their_dense_count():
    spikes, params, _ = random_network(0)          # layers 8 -> 7 -> 6 -> 3, T = 5, B = 4
    record = []
    out = stbp(spikes, params, record=record, with_activity=True).data
    sizes = (8, 7, 6, 3)
    for b in range(4):
        per_layer = [r[:, b].sum(axis=0) for r in record]
        input_sops = per_layer[0].sum() * 7        # the encoder's spikes: not trainable, not counted
        sops = spiking_counts(sizes, 5, per_layer)["sops"] - input_sops
        assert out[b, -1] == pytest.approx(sops / (5 * (7 * 6 + 6 * 3)), rel=1e-12)
    assert activity_weights(params, 5) == [6 / (5 * 60), 3 / (5 * 60)]


@pytest.mark.parametrize("detach_reset", [False, True])
@pytest.mark.parametrize("with_voltage", [False, True])
def test_activity_fused_equals_composed(detach_reset, with_voltage):
    spikes, params, w = random_network(3)
    extra = [np.random.default_rng(9).standard_normal(w.shape)] if with_voltage else []
    w = np.concatenate([w] + extra + [np.random.default_rng(4).standard_normal((len(w), 1)) * 50], axis=1)
    fused_out = stbp(spikes, params, detach_reset, with_voltage=with_voltage, with_activity=True)
    (fused_out * Tensor(w)).sum().backward()
    fused = [p.grad.copy() for p in params]
    for p in params:
        p.grad = None
    out = run_composed(spikes, params, detach_reset, with_voltage=with_voltage, with_activity=True)
    np.testing.assert_allclose(out.data, fused_out.data, atol=1e-12)
    (out * Tensor(w)).sum().backward()
    for k, (g_fused, p) in enumerate(zip(fused, params)):
        np.testing.assert_allclose(g_fused, p.grad, atol=1e-10, rtol=0, err_msg=f"param {k}")


@pytest.mark.parametrize("detach_reset", [False, True])
def test_activity_gradient_matches_finite_differences_of_the_ramp_forward(monkeypatch, detach_reset):
    import snnrl.lif
    spikes, params, w = random_network(4)
    w = np.concatenate([w, np.full((len(w), 1), 30.0)], axis=1)   # the activity weighed heavily
    oracle = RampForward(freeze=detach_reset)
    monkeypatch.setattr(snnrl.lif, "lif_forward", oracle)
    (stbp(spikes, params, detach_reset, with_activity=True) * Tensor(w)).sum().backward()

    def value():
        oracle.calls = 0
        return float((stbp(spikes, [Tensor(p.data) for p in params], with_activity=True).data * w).sum())
    for k, p in enumerate(params[:-2]):            # the output layer's spikes cost no synapse
        assert np.abs(p.grad).sum() > 0
        np.testing.assert_allclose(p.grad, numeric_grad(value, p.data), atol=1e-7, rtol=1e-6, err_msg=f"param {k}")


def test_an_unused_activity_leaves_the_gradient_bit_for_bit():
    spikes, params, w = random_network(1)
    (stbp(spikes, params) * Tensor(w)).sum().backward()
    plain = [p.grad.copy() for p in params]
    for p in params:
        p.grad = None
    out = stbp(spikes, params, with_activity=True)
    (out[:, :-1] * Tensor(w)).sum().backward()
    for a, p in zip(plain, params):
        np.testing.assert_array_equal(a, p.grad)


def small_agent(penalty, seed=0):
    actor = SpikingActor(3, 2, hidden=(16, 16), timesteps=4, encoding="deterministic",
                         rng=np.random.default_rng(seed), decoding="population", population=4)
    config = DDPGConfig(critic_hidden=(16,), batch_size=8, buffer_size=64, warmup_steps=0,
                        spike_penalty=penalty, actor_lr=3e-3)
    return DDPG(actor, 3, 2, config, np.random.default_rng(seed))


def test_the_actor_step_adds_spike_penalty_times_the_mean_activity():
    obs = np.random.default_rng(2).uniform(-1, 1, (8, 3)).astype(np.float32)
    grads = {}
    for penalty in (0.0, 0.7):
        agent = small_agent(penalty)
        agent._actor_step(obs)
        grads[penalty] = [p.grad.copy() for p in agent.actor.parameters()]
    # by hand: the same loss, the penalty's gradient alone from the activity
    agent = small_agent(0.0)
    for p in agent.actor.parameters():
        p.grad = None
    agent.actor(obs)
    (agent.actor.activity.mean() * 0.7).backward()
    for p, g0, g1 in zip(agent.actor.parameters(), grads[0.0], grads[0.7]):
        by_hand = np.zeros_like(g0) if p.grad is None else p.grad   # the readout: no activity
        np.testing.assert_allclose(g1 - g0, by_hand, atol=1e-6)
    assert any(np.abs(p.grad).sum() > 0 for p in agent.actor.parameters())


def test_activity_cost_is_off_at_zero_or_without_an_activity():
    loss = Tensor(np.asarray(1.5))
    assert activity_cost(loss, object(), 2.0) is loss
    actor = SpikingActor(3, 2, hidden=(8,))
    actor(np.zeros((2, 3)))
    assert activity_cost(loss, actor, 0.0) is loss
    assert float(activity_cost(loss, actor, 2.0).data) == pytest.approx(1.5 + 2 * actor.activity.data.mean())


def test_the_penalty_lowers_the_activity():
    obs = np.random.default_rng(5).uniform(-1, 1, (8, 3)).astype(np.float32)
    after = {}
    for penalty in (0.0, 50.0):
        agent = small_agent(penalty)   # the same initial weights for both penalties
        agent.actor(obs)
        start = float(agent.actor.activity.data.mean())
        for _ in range(40):
            agent._actor_step(obs)
        agent.actor(obs)
        after[penalty] = float(agent.actor.activity.data.mean())
    assert start > 0.05
    assert after[50.0] < 0.5 * min(start, after[0.0])


def test_a_checkpoint_records_the_spike_penalty_only_when_it_is_on():
    assert "spike_penalty" not in DDPGConfig().to_dict()       # checkpoints made before it stay valid
    assert DDPGConfig(spike_penalty=0.5).to_dict()["spike_penalty"] == 0.5
    def read(d):   # as experiments.Protocol.from_settings reads a header
        return DDPGConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})
    assert read(DDPGConfig(spike_penalty=0.5).to_dict()) == DDPGConfig(spike_penalty=0.5)
    assert read(DDPGConfig().to_dict()) == DDPGConfig()
    with pytest.raises(ValueError, match="spike_penalty"):
        DDPGConfig(spike_penalty=-1.0)


def test_actor_loss_is_unchanged_by_the_activity_column():
    agent = small_agent(0.0)
    obs = np.random.default_rng(3).uniform(-1, 1, (8, 3)).astype(np.float32)
    action = agent.actor(obs)
    loss = actor_loss(agent.critics[0], obs, action, agent.actor.preactivation, 0.2)
    assert np.isfinite(float(loss.data))
    assert agent.actor.activity.shape == (8, 1)
