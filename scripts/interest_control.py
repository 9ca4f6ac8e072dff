"""The interest model's positive control: each goal-choice estimator in the toy world of
agent.learner.toy_world (goals whose error falls only when practised beside flat ones), over
many seeds, against a random goal and the oracle.

    python scripts/interest_control.py            # 12 seeds
    python scripts/interest_control.py --seeds 40

Prints, per estimator, the share of choices on the flat goals (whole run, second half), its
difference from a random goal's, and the learnable goals' mean final error: first in the
world of 3 + 6 goals, then in the world of 100 + 100 (agent.learner.toy_world.MANY_GOALS),
where interest per region of the goal space (``interest.mode = "regions"``) meets interest
per goal.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from agent.learner.config import InterestConfig
from agent.learner.toy_world import MANY_GOALS, REGION_ESTIMATOR, ToyWorld, run_toy

ESTIMATORS = {
    "random goal": InterestConfig(mode="random-goal"),
    "oracle": InterestConfig(mode="oracle"),
    "paper (default)": InterestConfig(),
    "windowed, W 10": InterestConfig(lp_rule="windowed"),
    "competence, W 10": InterestConfig(lp_rule="competence"),
    "competence, W 30": InterestConfig(lp_rule="competence", lp_window=30),
    "competence, W 10, no LP after random": InterestConfig(lp_rule="competence", lp_on_random_command=False),
    "competence, W 30, no LP after random": InterestConfig(
        lp_rule="competence", lp_window=30, lp_on_random_command=False
    ),
    "  + proportional": InterestConfig(
        lp_rule="competence", lp_window=30, lp_on_random_command=False, choice="proportional"
    ),
    "  + softmax T 0.05": InterestConfig(
        lp_rule="competence", lp_window=30, lp_on_random_command=False, choice="softmax", temperature=0.05
    ),
    "competence-abs, W 30, no LP after random": InterestConfig(
        lp_rule="competence-abs", lp_window=30, lp_on_random_command=False
    ),
    "windowed, W 30, no LP after random": InterestConfig(
        lp_rule="windowed", lp_window=30, lp_on_random_command=False
    ),
}

MANY_GOALS_ESTIMATORS = {
    "random goal": InterestConfig(mode="random-goal"),
    "oracle": InterestConfig(mode="oracle"),
    "paper (default)": InterestConfig(),
    "competence, W 30, no LP after random": ESTIMATORS["competence, W 30, no LP after random"],
    "  + proportional": ESTIMATORS["  + proportional"],
    "regions: competence-abs, W 30, split 60": REGION_ESTIMATOR,
    "regions: competence, W 30, split 60": replace(REGION_ESTIMATOR, lp_rule="competence"),
}


def print_table(world: ToyWorld, estimators: dict[str, InterestConfig], seeds: range) -> None:
    print(
        f"toy world: {world.learnable} learnable + {world.flat} flat goals, tau {world.tau:g} attempts, "
        f"noise {world.noise:g}, {world.iterations} iterations, {len(seeds)} seeds"
    )
    random_share = None
    print(f"{'estimator':42s} {'flat share':>10s} {'2nd half':>9s} {'- random':>9s} {'error':>7s}")
    for name, config in estimators.items():
        outcomes = [run_toy(config, seed, world) for seed in seeds]
        share = float(np.mean([o.flat_share for o in outcomes]))
        random_share = share if random_share is None else random_share
        late = np.mean([o.flat_share_second_half for o in outcomes])
        error = np.mean([o.learnable_error for o in outcomes])
        print(f"{name:42s} {share:10.3f} {late:9.3f} {share - random_share:+9.3f} {error:7.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=12)
    seeds = range(parser.parse_args().seeds)
    print_table(ToyWorld(), ESTIMATORS, seeds)
    print()
    print_table(MANY_GOALS, MANY_GOALS_ESTIMATORS, seeds)


if __name__ == "__main__":
    main()
