"""``python -m hitter_rs.train distill --output DIR [--minutes M] [--envs N] [--seed S] [--world W.toml]``
``python -m hitter_rs.train ppo --init DIR/policy.onnx --output DIR2 [--iterations N] [--world W.toml]``"""

from __future__ import annotations

import argparse
import json
import os
import sys


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(prog="python -m hitter_rs.train", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("distill", help="DAgger distillation of the model striking controller")
    d.add_argument("--output", required=True, help="folder for policy.onnx, metrics.csv, curve.png, train.json")
    d.add_argument("--minutes", type=float, default=20.0, help="wall-clock budget (default 20)")
    d.add_argument("--envs", type=int, default=16, help="simulated worlds (default 16)")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--iterations", type=int, default=None, help="stop after this many iterations instead")
    d.add_argument("--world", default=None, help="a world file (hitter sim --world); its [random] keys are drawn per ball")
    f = sub.add_parser("ppo", help="PPO fine-tuning (skrl, JAX) of a distilled policy")
    f.add_argument("--init", required=True, help="the policy.onnx to start from (written by distill)")
    f.add_argument("--output", required=True, help="folder for policy.onnx, metrics.csv, curve.png, train.json")
    f.add_argument("--iterations", type=int, default=50, help="PPO iterations (default 50)")
    f.add_argument("--envs", type=int, default=16, help="simulated worlds (default 16)")
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--warmup", type=int, default=10, help="critic-only iterations first (default 10)")
    f.add_argument("--policy-lr", type=float, default=1e-6, help="the actor's learning rate (default 1e-6)")
    f.add_argument("--eval-every", type=int, default=10,
                   help="evaluate the actor every K iterations (default 10) and write the checkpoint that returned most, "
                        "the start included (0: off, write the last)")
    f.add_argument("--eval-balls", type=int, default=128, help="balls per evaluation (default 128)")
    f.add_argument("--eval-margin", type=float, default=1.0,
                   help="standard errors a checkpoint must gain over the best before it to be kept (default 1)")
    f.add_argument("--rollouts", type=int, default=32, help="steps per world per iteration (default 32)")
    f.add_argument("--gae-lambda", type=float, default=0.95, help="GAE's lambda (default 0.95; 1: Monte Carlo returns)")
    f.add_argument("--rewards", default=None, help="a TOML file of reward weights (docs/training.md)")
    f.add_argument("--world", default=None, help="a world file (hitter sim --world); its [random] keys are drawn per ball")
    a = p.parse_args(argv)
    if a.command == "ppo":
        from .ppo import PpoSettings, run as run_ppo

        if min(a.iterations, a.envs, a.eval_balls, a.rollouts) <= 0 or min(a.warmup, a.eval_every, a.eval_margin) < 0:
            p.error("--iterations, --envs, --rollouts and --eval-balls must be positive, --warmup, --eval-every and "
                    "--eval-margin at least 0")
        if not (0 <= a.policy_lr < 1 and 0 <= a.gae_lambda <= 1):
            p.error("--policy-lr must be in [0, 1), --gae-lambda in [0, 1]")
        if os.path.abspath(os.path.join(a.output, "policy.onnx")) == os.path.abspath(a.init):
            p.error("--output would overwrite --init: choose another folder")
        rows = run_ppo(a.init, a.output, PpoSettings(iterations=a.iterations, envs=a.envs, seed=a.seed, warmup=a.warmup,
                                                   policy_lr=a.policy_lr, eval_every=a.eval_every, eval_balls=a.eval_balls,
                                                   eval_margin=a.eval_margin,
                                                   rollouts=a.rollouts, gae_lambda=a.gae_lambda, rewards=a.rewards,
                                                   world=a.world),
                       argv=["python", "-m", "hitter_rs.train", *argv])
        last = rows[-1]
        print(f"wrote {a.output}/policy.onnx: {a.iterations} iterations, {last['samples']} samples in "
              f"{last['wall_s']:.0f} s, last iteration's mean reward {last['reward_mean']:.4f}, "
              f"returns {last['return_rate']:.1%}")
        with open(os.path.join(a.output, "train.json"), encoding="utf-8") as f:
            best = json.load(f).get("best")
        if best:
            kept = "the start" if best["iteration"] == 0 else f"iteration {best['iteration']}"
            print(f"kept {kept}: it returned {best['eval_returned']} of {best['eval_balls']} evaluation balls "
                  f"(the start {best['start_eval_returned']}); the last actor is {a.output}/last.onnx")
    if a.command == "distill":
        from .distill import DistillSettings, run

        if a.minutes <= 0 or a.envs <= 0:
            p.error("--minutes and --envs must be positive")
        rows = run(a.output, DistillSettings(minutes=a.minutes, envs=a.envs, seed=a.seed, iterations=a.iterations,
                                               world=a.world),
                   argv=["python", "-m", "hitter_rs.train", *argv])
        last = rows[-1]
        print(f"wrote {a.output}/policy.onnx: {last['samples']} samples in {last['wall_s']:.0f} s, "
              f"loss {last['loss']:.4g}, student returns {last['student_return_rate']:.1%} "
              f"(last {last['student_episodes']} student-only balls)")
    return 0


def _main():
    """Errors of the inputs (a missing or foreign --init, an output that cannot
    be written) end with one line and exit status 1, not a traceback."""
    try:
        return main()
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(_main())
