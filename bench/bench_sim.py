"""Benchmark (not a test): simulated trials per second, physics and planning alone (no ROS, no rendering).

For each action (on the vertical cylinder, the objects of its study) runs trials with random angles and
positions in one reused pybullet world and prints trials per second, the time split between planning (IK and
splines) and execution (physics at 240 Hz), and the ratio to real time: a trial lasts 20 sample intervals plus
the settling until the object is at rest (at most 1 s) of simulated time, so real time allows 1 / duration trials
per second.

Run: .venv/bin/python bench/bench_sim.py [--trials 20]
"""

from __future__ import annotations

import argparse
import time

from tqdm import tqdm

from af_sim import actions, trial


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=20, help="trials per action (default 20)")
    args = parser.parse_args()
    cases = [("single", "poke")] + [("multi", name) for name in trial.STUDY_ACTIONS["multi"]]
    rows = []
    with trial.TrialRunner() as runner:
        for study, action in tqdm(cases, desc="actions"):
            plan_s = execute_s = sim_s = 0.0
            for seed in range(args.trials):
                spec = trial.make_trial_spec(action, "vertical_cylinder", study=study, seed=seed)
                started = time.perf_counter()
                execution = runner.start(spec)
                planned = time.perf_counter()
                result = execution.finish()
                plan_s += planned - started
                execute_s += time.perf_counter() - planned
                sim_s += result.duration
            rows.append((action, args.trials, plan_s, execute_s, sim_s))
    print(
        f"{'action':<16}{'trials/s':>10}{'plan ms':>10}{'physics ms':>12}{'real-time trials/s':>20}{'x real time':>13}"
    )
    totals = [0, 0.0, 0.0, 0.0]
    for action, count, plan_s, execute_s, sim_s in rows:
        rate = count / (plan_s + execute_s)
        realtime = count / sim_s
        print(f"{action:<16}{rate:>10.1f}{plan_s / count * 1e3:>10.1f}{execute_s / count * 1e3:>12.1f}"
              f"{realtime:>20.2f}{rate / realtime:>13.1f}")  # fmt: skip
        for k, value in enumerate((count, plan_s, execute_s, sim_s)):
            totals[k] += value
    count, plan_s, execute_s, sim_s = totals
    rate, realtime = count / (plan_s + execute_s), count / sim_s
    print(f"{'overall':<16}{rate:>10.1f}{plan_s / count * 1e3:>10.1f}{execute_s / count * 1e3:>12.1f}"
          f"{realtime:>20.2f}{rate / realtime:>13.1f}")  # fmt: skip
    print(
        f"physics: {actions.SAMPLE_INTERVALS} intervals per action at 240 Hz plus settling until the object is at rest"
        f" (at most {trial.SETTLE_TIME} s)"
    )


if __name__ == "__main__":
    main()
