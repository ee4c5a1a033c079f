"""snnrl.exploration: noise on the fingers only, adaptive parameter-space noise and noise
scaled by a network trained with an entropy bonus, and end_to_end_reward's scheme choosing
them (design §17)."""

import numpy as np
import pytest

from snnrl.autograd import Tensor
from snnrl.exploration import EntropyNoise, FingerNoise, ParameterNoise
from snnrl.experiments import Protocol, make_agent
from snnrl.her_ddpg import HerDDPG
from snnrl.tasks import TASKS
from snnrl.tasks.reward_only import FINGERS, RewardScheme


def learner(agent="ddpg", warm=True, seed=0):
    """A reach learner; `warm`: past its warm-up, so it explores with its actor."""
    out = make_agent("reach", agent, Protocol(), np.random.default_rng(seed))
    if warm:
        out.steps = out.config.warmup_steps
    return out


def observations(n, seed=1):
    return np.random.default_rng(seed).uniform(-1, 1, (n, 9)).astype(np.float32)


def test_finger_noise_moves_only_its_entries_by_the_learner_s_own_noise():
    plain, fingers = learner(), FingerNoise(learner(), dims=(1,))
    for obs in observations(5):
        clean = plain.act(obs, explore=False)
        noisy = plain.act(obs, explore=True)            # the learner's own noise, all entries
        got = fingers.act(obs, explore=True)
        assert got[0] == clean[0] and got[1] == noisy[1] and noisy[0] != clean[0]
        assert np.array_equal(fingers.act(obs, explore=False), clean)


def test_before_the_warm_up_ends_both_act_as_the_learner():
    for make in (lambda l: FingerNoise(l, dims=(1,)), lambda l: ParameterNoise(l, np.random.default_rng(5))):
        twin, wrapped = learner(warm=False), make(learner(warm=False))
        for obs in observations(3):
            assert np.array_equal(wrapped.act(obs, explore=True), twin.act(obs, explore=True))


def test_parameter_noise_keeps_one_perturbation_per_episode_and_leaves_the_actor_alone():
    inner = learner()
    weights = [p.data.copy() for p in inner.actor.parameters()]
    noisy = ParameterNoise(inner, np.random.default_rng(5), sigma=0.3)
    obs = observations(2)
    first = noisy.act(obs[0], explore=True)
    assert np.array_equal(noisy.act(obs[0], explore=True), first)      # the same weights all episode
    assert not np.array_equal(first, inner.act(obs[0], explore=False))
    assert all(np.array_equal(p.data, w) for p, w in zip(inner.actor.parameters(), weights))
    noisy.observe(obs[0], first, 0.0, obs[1], False, True)              # the episode ends
    assert noisy.perturbed is None and len(noisy.distances) == 1
    assert not np.array_equal(noisy.act(obs[0], explore=True), first)   # a new perturbation


@pytest.mark.parametrize("target, grows", [(10.0, True), (1e-6, False)])
def test_parameter_noise_adapts_its_scale_to_the_target_distance(target, grows):
    noisy = ParameterNoise(learner(), np.random.default_rng(5), target=target, sigma=0.1, adapt=1.5)
    obs = observations(4)
    for k in range(3):
        noisy.act(obs[k], explore=True)
        noisy.observe(obs[k], np.zeros(2, np.float32), 0.0, obs[k + 1], True)
    assert noisy.sigmas == pytest.approx([0.1, 0.15, 0.225] if grows else [0.1, 0.1 / 1.5, 0.1 / 2.25])
    assert all(d > 0 for d in noisy.distances)


def test_the_spiking_actor_s_perturbed_copy_draws_a_stream_of_its_own():
    inner = learner("hybrid")
    state = inner.actor.rng.bit_generator.state
    noisy = ParameterNoise(inner, np.random.default_rng(5))
    noisy.act(observations(1)[0], explore=True)
    assert inner.actor.rng.bit_generator.state == state                  # the learner's stream untouched
    assert noisy.perturbed.rng is not inner.actor.rng


def test_bad_settings_are_named():
    for kwargs, words in (({"target": 0}, "target must be a positive number"),
                          ({"sigma": -1.0}, "sigma must be a positive number"),
                          ({"adapt": 1.0}, "adapt must be a number > 1")):
        with pytest.raises(ValueError, match=words):
            ParameterNoise(learner(), np.random.default_rng(0), **kwargs)
    with pytest.raises(ValueError, match="sigma_range must be"):
        EntropyNoise(learner(), np.random.default_rng(0), sigma_range=(0.5, 0.1))
    with pytest.raises(ValueError, match="exploration must be one of action, fingers, parameters, entropy"):
        RewardScheme(exploration="soft")


def test_the_scheme_wraps_its_learner_and_records_a_choice_only_off_its_default():
    task = TASKS["end_to_end_reward"]
    assert "exploration" not in RewardScheme().settings()                # old checkpoints stay valid
    assert RewardScheme(exploration="fingers").settings()["exploration"] == "fingers"
    from snnrl.agents import DDPG_ALGORITHM
    from snnrl.experiments import make_actor
    env = task.env()
    assert RewardScheme(exploration="entropy").settings()["exploration"] == "entropy"
    for choice, kind in (("action", HerDDPG), ("fingers", FingerNoise), ("parameters", ParameterNoise),
                         ("entropy", EntropyNoise)):
        run = RewardScheme(exploration=choice).begin(task, 3)
        rng = np.random.default_rng(0)
        actor = make_actor("ddpg", env.obs_dim, env.act_dim, Protocol(), rng)
        built = run.learner(DDPG_ALGORITHM, actor, env.obs_dim, env.act_dim, Protocol(), rng, 4)
        assert type(built) is kind
        assert built.takes_info and built.actor is actor and built.steps == 0   # the learner's, delegated
        if choice == "fingers":
            assert built.mask.tolist() == [i == FINGERS for i in range(env.act_dim)]


def test_entropy_noise_scales_the_learner_s_own_noise_by_sigma_of_the_state():
    plain, noisy = learner(), EntropyNoise(learner(), np.random.default_rng(5))
    for obs in observations(4):
        clean = plain.act(obs, explore=False)
        sigma = np.exp(noisy.log_sigma(obs[None]).data[0])
        expected = np.clip(clean + sigma * plain._unit_noise(), -1, 1)    # the same stream, AR(1) state
        np.testing.assert_allclose(noisy.act(obs, explore=True), expected, rtol=0, atol=1e-6)
        assert np.array_equal(noisy.act(obs, explore=False), clean)
    assert np.all((sigma >= 0.01 - 1e-7) & (sigma <= 1.0 + 1e-7))


class Penalised:
    """A stand-in critic, Q(s, a) = -10 |a|^2 where s_0 > 0 and 0 elsewhere: noise costs
    only in half of the state space."""
    fused = False

    def __call__(self, obs, action):
        weight = Tensor((10.0 * (obs[:, :1] > 0)).astype(np.float32))
        return -(weight * action * action).sum(axis=1)


def test_entropy_noise_learns_less_noise_where_the_critic_says_noise_costs():
    """Trained against Penalised, sigma(s) ends lower where s_0 > 0 than elsewhere (from
    about equal), and the temperature moves the mean log sigma towards log noise_std()."""
    inner = learner()
    states = observations(256, seed=2)
    for obs in states:
        inner.buffer.add(obs, np.zeros(inner.act_dim, np.float32), 0.0, obs, False)
    inner.critics[0] = Penalised()
    noisy = EntropyNoise(inner, np.random.default_rng(5), lr=3e-3)
    costly, free = states[states[:, 0] > 0], states[states[:, 0] <= 0]
    before = [float(noisy.log_sigma(s).data.mean()) for s in (costly, free)]
    assert abs(before[0] - before[1]) < 0.2                 # no place preferred at the start
    for _ in range(300):
        noisy._step()
    after = [float(noisy.log_sigma(s).data.mean()) for s in (costly, free)]
    assert after[0] < after[1] - 1.0, (before, after)
    target = np.log(inner.noise_std())
    assert abs(noisy.mean_log_sigmas[-1] - target) < abs(noisy.mean_log_sigmas[0] - target)
    assert len(noisy.alphas) == 300 and noisy.alphas[-1] < noisy.alphas[0]   # sigma above target: alpha down

