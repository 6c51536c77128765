"""The paper's scenario through `sc.run`, then a plot of the run.

    python examples/python/paper_run.py [--out out/python-paper] [--duration 120]

Writes what `swarmcover run` writes (metrics.csv, summary.json, scenario.toml, plots/) under
the BGF controller with the robots' true gains (0.7, 1.3), prints the summary's main
figures, and draws (into OUT/plots/python_errors_and_cost.png) the distance errors e_k(t) and the coverage cost J(t) from metrics.csv
with matplotlib when it is installed (`pip install matplotlib`); without it, the plots the
run itself drew are in OUT/plots.
"""

import argparse
import csv
import pathlib

import swarmcover as sc

ap = argparse.ArgumentParser()
ap.add_argument("--out", default="out/python-paper")
ap.add_argument("--duration", type=float, default=120.0)
ap.add_argument("--backend", default="auto")
args = ap.parse_args()
out = pathlib.Path(args.out)

summary = sc.run(preset="paper-tuned", out=out, duration=args.duration, controller="bgf",
                 gains=(0.7, 1.3), seed=0, backend=args.backend, force=True)
print(f"{summary['steps']} steps on {summary['adapter']} in {summary['wall_time_s']:.2f} s")
for w in summary["triggers"]:
    settle = "never" if w["settling_time"] is None else f"{w['settling_time']:.2f} s"
    print(f"  trigger at {w['at']:5.1f} s: settling {settle}, integral e^2 {w['integral_e2']:.3f}")
print(f"final max |a_hat - a| = {summary['final_max_aerr']:.4f}")

try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    print(f"matplotlib is not installed: see the run's own plots in {out / 'plots'}")
    raise SystemExit(0)

rows = list(csv.DictReader(open(out / "metrics.csv")))
t = [float(r["t"]) for r in rows]
n = summary["scenario"]["agents"]["count"]
fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
for k in range(n):
    ax1.plot(t, [float(r[f"e_{k}"]) for r in rows], label=f"agent {k}")
ax1.set_ylabel("distance error e_k (m)")
ax1.legend(fontsize="small")
ax2.plot(t, [float(r["J"]) for r in rows], color="k")
ax2.set_ylabel("coverage cost J")
ax2.set_xlabel("t (s)")
for w in summary["triggers"]:
    for ax in (ax1, ax2):
        ax.axvline(w["at"], color="grey", lw=0.5, ls="--")
fig.tight_layout()
path = out / "plots" / "python_errors_and_cost.png"  # inside plots/: a re-run replaces it
fig.savefig(path, dpi=100)
print(f"wrote {path}")
