"""A batch of coverage environments driven by the Lloyd reference policy.

    python examples/python/lloyd_batch.py [--envs 64] [--agents 16] [--steps 100]

Every environment draws its own random Gaussian-mixture density; each agent heads for the
centroid of its Voronoi cell. Prints each environment's normalised coverage cost falling
(summarised over the batch) and the speed of the batched step.
"""

import argparse
import time

import numpy as np

import swarmcover as sc
from swarmcover.envs import CoverageVecEnv

ap = argparse.ArgumentParser()
ap.add_argument("--envs", type=int, default=64)
ap.add_argument("--agents", type=int, default=16)
ap.add_argument("--grid", type=int, default=128)
ap.add_argument("--steps", type=int, default=100)
ap.add_argument("--seed", type=int, default=0)
args = ap.parse_args()

env = CoverageVecEnv(args.envs, args.agents, grid=args.grid, seed=args.seed, max_steps=args.steps)
policy = sc.policies.Lloyd(gain=2.0)
obs, info = env.reset(seed=args.seed)
start = info["coverage_cost"].copy()
returns = np.zeros(args.envs)
t0 = time.perf_counter()
for step in range(args.steps):
    obs, reward, terminated, truncated, info = env.step(policy(obs, info))
    returns += reward
    if step % 20 == 0 or step == args.steps - 1:
        ratio = info["coverage_cost"] / start
        print(f"step {step + 1:4d}: cost / initial cost  median {np.median(ratio):.3f}  worst {ratio.max():.3f}")
elapsed = time.perf_counter() - t0
print(f"every environment lowered its cost: {bool((info['coverage_cost'] < start).all())}")
print(f"mean episode return (fraction of the initial cost removed): {returns.mean():.3f}")
print(f"{args.envs * args.steps / elapsed:,.0f} environment-steps/s on {env.batch.adapter}")
