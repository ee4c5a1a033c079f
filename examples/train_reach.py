"""Train a reach agent from Python on a small budget, save it, load it back and evaluate
it on the paper's 10 evaluation environments: snnrl's Python API in five lines.

    python examples/train_reach.py [--agent hybrid] [--episodes 20] [--trials 5] [--out reach.npz]

At the paper's budget (--episodes 100, 2 training environments) a hybrid reach training
takes a few minutes on one core; 20 episodes per environment is a first look.
"""

import argparse

import snnrl


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent", default="hybrid", help="hybrid (spiking actor) or ddpg (deep actor)")
    parser.add_argument("--episodes", type=int, default=20, help="episodes per training environment")
    parser.add_argument("--trials", type=int, default=5, help="trials per evaluation environment")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="reach-agent.npz", help="where the checkpoint goes")
    args = parser.parse_args(argv)

    protocol = snnrl.Protocol(episodes_per_env=args.episodes)
    result = snnrl.train("reach", args.agent, seed=args.seed, protocol=protocol)
    snnrl.save(args.out, result, protocol)
    actor, _ = snnrl.load(args.out)                    # the weights of the best training check
    summary = snnrl.summarise(snnrl.evaluate("reach", actor, trials=args.trials, seed=args.seed))

    print(f"{args.agent} reach, {result['env_steps']} steps, best check {result['best_check']:.2f} "
          f"at episode {result['best_episode']}; saved to {args.out}")
    print(f"evaluation: success {summary['success_mean']:.3f} ± {summary['success_std']:.3f} over 10 "
          f"environments x {args.trials} trials, time {summary['time_mean'] or float('nan'):.2f} s")
    return summary


if __name__ == "__main__":
    main()
