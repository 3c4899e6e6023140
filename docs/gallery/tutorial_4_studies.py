"""
Studies on a cluster
====================

A study is a set of closed-loop cases — a grid of scenario overrides, a
region-of-attraction map, a Monte Carlo draw — each one a simulation that
writes one JSON file under ``<out>/cases/``. The cases run in this process,
in local processes, or on a Dask cluster; a study run again reruns only the
cases that are missing, failed or stale (their key covers the resolved
scenario, the user modules it loads and the versions).

Here the cluster is a `distributed.LocalCluster` of two workers started
by `local_cluster`; on real machines start ``dask scheduler`` on one and
``dask worker tcp://HOST:8786`` on the others, and pass the address the
same way (``ofnmpc sweep ... --scheduler tcp://HOST:8786`` on the command
line).
"""

# %%
# A sweep over the observer's e, on two Dask workers
# --------------------------------------------------
import logging
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

from drake_ofnmpc.studies import Engine, local_cluster, run_sweep

# sphinx_gallery_start_ignore
__import__("distributed")  # its loggers exist once it is imported
for _name in list(logging.root.manager.loggerDict):
    if _name.startswith("distributed"):
        logging.getLogger(_name).setLevel(logging.WARNING)
# sphinx_gallery_end_ignore
out = Path(tempfile.mkdtemp()) / "sweep_e"
grid = {"observer.e": [0.02, 0.01, 0.005]}
fixed = ["duration=1.5", "controller.mode=rti"]

with local_cluster(n_workers=2, processes=False) as cluster:
    rows = run_sweep(
        "output_feedback", fixed, grid, out, Engine(scheduler=cluster.scheduler_address)
    )

# Each row: the grid values, then the case's metrics. The output-feedback
# loop is compared with its state-feedback twin (same controller, true
# state): max over the link and rotor angles of |X − X_sf| after 0.5 s —
# Theorem 4.2's claim is that it shrinks with e.
for r in rows:
    print(
        f"e = {r['observer.e']:<6} status {r['status']:<4} "
        f"max |X − X_sf| after 0.5 s = {r['max_err_vs_sf_after_0.5s']:.2e} rad"
    )

# %%
# Resuming
# --------
# Run again into the same folder, the finished cases are read back, not
# simulated (here: in this process, with no cluster at all).
again = run_sweep("output_feedback", fixed, grid, out, Engine(jobs=1))
assert [r["cost"] for r in again] == [r["cost"] for r in rows]
print(sorted(p.name for p in (out / "cases").iterdir())[:3], "...")

# %%
# The table
# ---------
# ``sweep.csv`` holds one row per case: the grid values, then the metrics.
e = [r["observer.e"] for r in rows]
err = [r["max_err_vs_sf_after_0.5s"] for r in rows]
fig, ax = plt.subplots(figsize=(6, 3.5))
ax.loglog(e, err, "o-")
ax.set_xlabel("observer e")
ax.set_ylabel("max |X − X_sf| of the angles\nafter 0.5 s [rad]")
ax.grid(True, which="both", alpha=0.3)
fig.tight_layout()
