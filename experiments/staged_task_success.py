"""How many tasks the expert completed in the episodes a (running or killed)
``mowm generate-sim-data`` has staged so far: its ``<root>.staging/*/DONE.json`` records.

    python experiments/staged_task_success.py <run dir>/data/calvin_sim.staging

The DART figure of experiments/results/policy_recipe.md (session 11: ``data.action_noise:
0.1``, 0 of 320 tasks in the first 20 episodes) came from this count.
"""

import glob
import json
import sys

done = [json.load(open(f)) for f in sorted(glob.glob(f"{sys.argv[1]}/*/DONE.json"))]
tasks = [t for d in done for t in d["tasks"]]
ok = sum(t.get("end") is not None for t in tasks)
frames = sum(d["length"] for d in done)
print(f"{len(done)} episodes, {ok} / {len(tasks)} tasks completed, {frames} frames")
