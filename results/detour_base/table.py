"""The summary table (markdown) of the sweep JSON files given on the command line."""

import json
import sys

print(
    "| suite | setting | collisions | finished | pos RMSE median / worst (m) | impulse median "
    "(kN s) | interventions | stuck worst (s) |"
)
print("|---|---|---|---|---|---|---|---|")
for path in sys.argv[1:]:
    for r in json.load(open(path)):
        s = r["summary"]
        suite = "held-out" if r["suite_seed"] == 914_067_325 else f"validation ({r['suite_seed']})"
        print(
            f"| {suite} | {r['config']} | {s['collisions']}/{s['episodes']} | "
            f"{100 * s['finished']:.0f} % | "
            f"{s['pos_rmse_median']:.2f} / {s['pos_rmse_worst']:.1f} | "
            f"{s['thrust_impulse_median'] / 1e3:.1f} | {100 * s['intervention_rate']:.1f} % | "
            f"{s['t_stuck_worst']:.1f} |"
        )
