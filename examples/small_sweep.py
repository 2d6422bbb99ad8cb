"""
A small sweep: Hopfield β against gradient gain over seeds and noise levels
===========================================================================

A sweep design holds grids of estimator settings and a design of seeds and noise levels
on one scenario. Here: the Hopfield network's β and the gradient law's gain, three noise
seeds, noise free and at 30 dB SNR, on the quick manipulator scenario (the design of
``examples/sweep_beta_k.toml`` without its RLS samples). ``run_sweep`` expands it into runs
with stable ids and computes them in batched chunks; ``scheduler="dask"`` (or
``hopfield-id sweep examples/sweep_beta_k.toml --scheduler dask``) runs the same chunks on
a Dask cluster. The metric is ``param_error``: the RMS parameter error over the record,
divided by the box half width, averaged over parameters.
"""

# %%
# Expand and run the design
# -------------------------
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

from hopfield_id import design_from_dict, expand, run_sweep

# The same tables as a SWEEP.toml file, as a dictionary.
design = design_from_dict({
    "name": "beta-k-small",
    "scenario": {"builtin": "manipulator", "quick": True},
    "estimators": {"hopfield": {"substeps": 4, "grid": {"beta": [0.02, 0.2, 2.0, 20.0]}},
                   "gradient": {"grid": {"gain": [1.0, 10.0, 100.0]}}},
    "design": {"seeds": 3, "snr_db": [float("inf"), 30.0]},
})
print(len(expand(design)), "runs")
out = Path(tempfile.mkdtemp(prefix="sweep_")) / "beta-k"
sweep = run_sweep(design, out, scheduler="local", progress=False)
table = sweep.table
print(table[["estimator", "beta", "gain", "snr_db", "seed", "param_error"]].head(8))

# %%
# Median error against the main setting
# -------------------------------------
fig, axes = plt.subplots(1, 2, figsize=(9, 3.8), layout="constrained")
for ax, (name, setting) in zip(axes, (("hopfield", "beta"), ("gradient", "gain")),
                               strict=True):
    rows = table[table["estimator"] == name]
    for snr, group in rows.groupby("snr_db"):
        med = group.groupby(setting)["param_error"].median()
        ax.loglog(med.index, med.values, "o-", label=f"SNR {snr:g} dB")
    ax.set_xlabel(setting)
    ax.set_title(name)
axes[0].set_ylabel("median param_error")
axes[0].legend()
fig.suptitle("sweep_beta_k.toml: median over 3 seeds")
