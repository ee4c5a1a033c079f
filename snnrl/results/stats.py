"""How sure the tables are (design §13): 95% confidence intervals by stratified bootstrap,
and the comparison of two agents (the hybrid agent against classical DDPG).

Three seeds are few, and trainings diverge in float rounding between CPUs and BLAS
kernels, so every table entry carries an interval (Agarwal et al., NeurIPS 2021, "Deep
RL at the edge of the statistical precipice"). The score of (seed, environment) is its
success over trials; a replicate resamples, per environment, the seeds' scores with
replacement (the stratified bootstrap) and takes the table's aggregate; 10,000
replicates, percentile interval, from a generator of the run's own. All replicates are
drawn at once as index arrays: no Python loop over them.

A treatment against a baseline (hybrid against DDPG): the difference of the aggregates,
and the probability of improvement P(hybrid > DDPG): per environment, the share of
(hybrid seed, DDPG seed) pairs in which the hybrid scores higher, ties counted half,
averaged over environments.

One seed has no spread to resample: its bootstrap would give a zero-width interval that
says nothing, so a one-seed run (e.g. --quick) gets no intervals and no verdict.
"""

import zlib

import numpy as np

REPLICATES = 10_000
LEVEL = 0.95
STATS_SEED = 20231302          # the intervals' own generator (not a training or evaluation seed)
MIN_SEEDS = 2                  # fewer seeds than this: no interval (None), verdict "cannot tell"


def scores(records_per_seed):
    """Success per (seed, environment), shape (seeds, envs), from evaluate()'s records
    (one list per seed of one list per environment of trial records)."""
    return np.array([[np.mean([r["success"] for r in env]) for env in seed] for seed in records_per_seed])


def time_cells(records_per_seed):
    """(sum of the successes' times, number of successes) per (seed, environment)."""
    sums = [[sum(r["time"] for r in env if r["success"]) for env in seed] for seed in records_per_seed]
    counts = [[sum(bool(r["success"]) for r in env) for env in seed] for seed in records_per_seed]
    return np.array(sums, float), np.array(counts, float)


def resample(n_seeds, n_envs, rng, replicates=REPLICATES):
    """Seed indices (replicates, seeds, envs): per environment, seeds drawn with replacement."""
    return rng.integers(0, n_seeds, (replicates, n_seeds, n_envs))


def pick(cells, index):
    """cells (seeds, envs) at a resample's indices -> (replicates, seeds, envs)."""
    return cells[index, np.arange(cells.shape[1])]


def interval(values, level=LEVEL):
    """The percentile interval of bootstrap replicates; None if they are undefined."""
    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    if not len(values):
        return None
    tail = 100 * (1 - level) / 2
    return [float(np.percentile(values, tail)), float(np.percentile(values, 100 - tail))]


def success_interval(cells, rng):
    """CI of the table's success (mean over environments of the mean over seeds)."""
    if len(cells) < MIN_SEEDS:
        return None
    return interval(pick(cells, resample(*cells.shape, rng)).mean(axis=(1, 2)))


def time_interval(sums, counts, rng):
    """CI of the table's time: the mean over every successful trial, pooled."""
    if len(sums) < MIN_SEEDS:
        return None
    index = resample(*sums.shape, rng)
    with np.errstate(invalid="ignore", divide="ignore"):
        return interval(pick(sums, index).sum(axis=(1, 2)) / pick(counts, index).sum(axis=(1, 2)))


def improvement_probability(a, b):
    """P(a > b): per environment, the share of seed pairs with a's score above b's (ties
    half), averaged over environments; a (.., seeds_a, envs), b (.., seeds_b, envs)."""
    diff = a[..., :, None, :] - b[..., None, :, :]
    wins = (diff > 0) + 0.5 * (diff == 0)
    return wins.mean(axis=(-3, -2)).mean(axis=-1)


def compare(treatment, baseline, rng, names=("hybrid", "DDPG")):
    """A treatment against a baseline from their (seeds, envs) scores: the difference of
    success with its interval, the probability of improvement with its interval, and a
    verdict ("<name> ahead" or "cannot tell"; `names` are the two agents' short names)."""
    out = {"difference": float(treatment.mean() - baseline.mean()), "difference_ci": None,
           "p_improvement": float(improvement_probability(treatment, baseline)), "p_improvement_ci": None,
           "verdict": "cannot tell"}
    if min(len(treatment), len(baseline)) < MIN_SEEDS:
        return out
    t, b = pick(treatment, resample(*treatment.shape, rng)), pick(baseline, resample(*baseline.shape, rng))
    lo, hi = out["difference_ci"] = interval(t.mean(axis=(1, 2)) - b.mean(axis=(1, 2)))
    out["p_improvement_ci"] = interval(improvement_probability(t, b))
    out["verdict"] = f"{names[0]} ahead" if lo > 0 else f"{names[1]} ahead" if hi < 0 else "cannot tell"
    return out


def generator(*key):
    """The generator of one table entry's intervals (key: e.g. "reach", "hybrid"): the same
    run gives the same intervals, and an entry's do not depend on which others were made."""
    return np.random.default_rng([STATS_SEED, zlib.crc32(" ".join(map(str, key)).encode())])
