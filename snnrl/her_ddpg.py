"""DDPG with hindsight experience replay (Andrychowicz et al. 2017) for either actor, a
learner like DDPG (design §17): every transition is stored as it happened and, when its
episode ends, `k` more times with the goal moved to where the box went at a later step of
the same episode (HER's "future" strategy), its observation and reward recomputed by the
task's own functions. Which quantities a step records, and how a goal enters the
observation and the reward, is a task's business (snnrl.tasks.reward_only).

    for each transition t of an episode of T steps, k times:
        f ~ U{t, ..., T - 1}                    (a later step of the same episode)
        G' = the box's position after step f    (the achieved goal)
        (s', a, r', s2', terminated') = relabel(s, s2, sensed_t, G')  stored as well

A relabelled transition terminates where the task's reward function says so at G' (its
goal case, or a knock, which no goal undoes); the original one is stored unchanged.
"""

from snnrl.ddpg import DDPG, ReplayBuffer
from snnrl.validate import whole


class HerDDPG(DDPG):
    """snnrl.ddpg.DDPG whose replay also holds each episode relabelled `k` times (module
    docstring). relabel(obs, next_obs, sensed, goal) -> (obs, next_obs, reward, terminated);
    achieved(sensed) -> the goal the step reached; `sensed` is what the step's info holds
    under "sensed". The replay holds buffer_size (1 + k) transitions, so relabelled copies
    do not push out the episodes they come from sooner than DDPG's own would."""

    takes_info = True            # experiments.run_episode passes each step's info

    def __init__(self, actor, obs_dim, act_dim, config=None, rng=None, update_every=1,
                 relabel=None, achieved=None, k=4):
        super().__init__(actor, obs_dim, act_dim, config, rng, update_every)
        if not whole(k):
            raise ValueError(f"k (relabelled copies per transition) must be an integer >= 0, got {k!r}")
        if k and (relabel is None or achieved is None):
            raise ValueError("HerDDPG with k > 0 needs the task's relabel and achieved functions")
        self.k, self.relabel, self.achieved = int(k), relabel, achieved
        self.buffer = ReplayBuffer(obs_dim, act_dim, self.config.buffer_size * (1 + self.k))
        self.episode = []            # (obs, act, next_obs, sensed) of the episode so far
        self.relabelled = 0          # relabelled transitions stored

    def observe(self, obs, act, rew, next_obs, terminated, truncated=False, info=None):
        """DDPG's observe; at the episode's end its transitions are stored relabelled too."""
        if self.k:
            if info is None or "sensed" not in info:
                raise ValueError("HerDDPG needs each step's info with 'sensed' (a task that records it)")
            self.episode.append((obs, act, next_obs, info["sensed"]))
        losses = super().observe(obs, act, rew, next_obs, terminated, truncated)
        if terminated or truncated:
            self._store_relabelled()
        return losses

    def _store_relabelled(self):
        """k copies of every transition of the episode just ended, each with a future goal."""
        episode, self.episode = self.episode, []
        steps = len(episode)
        for t, (obs, act, next_obs, sensed) in enumerate(episode):
            for f in self.rng.integers(t, steps, self.k):          # HER's "future" strategy
                goal = self.achieved(episode[f][3])
                o, o2, reward, terminated = self.relabel(obs, next_obs, sensed, goal)
                self.buffer.add(o, act, reward, o2, terminated)
                self.relabelled += 1
