"""
Real data: the EMPS benchmark
=============================

The Electro-Mechanical Positioning System (Janot, Gautier and Brunot, 2019 Workshop on
Nonlinear System Identification Benchmarks) ships with the package. Its model
``gtau vir = M q'' + Fv q' + Fc sign(q') + offset`` is linear in the mass, the viscous and
Coulomb friction and an offset. This example runs what ``hopfield-id example emps`` runs
(the Hopfield network and RLS replayed over the 1 kHz record, validated on the second
record) without the extra evidence of the full command, and plots the estimates against
the published IDIM-LS values.
"""

# %%
# Run the study
# -------------
import matplotlib.pyplot as plt

from hopfield_id import diagnostics_text
from hopfield_id.studies.emps import EMPS_PARAMETERS, run_emps

out = run_emps(diagnostics=False)
summary = out["summary"]
print("published:", summary["reference"])
for name, s in summary["estimators"].items():
    print(name, {p: round(v, 3) for p, v in s["final"].items()})
for name, v in summary["validation"].items():
    print("validation on DATA_EMPS_PULSES,", name,
          f"force fit {v['force_fit_percent']:.2f} %")

# %%
# Identifiability and uncertainty of the record
# ---------------------------------------------
print(diagnostics_text(out["identifiability"], truth=summary["reference"]))

# %%
# The estimates over the record
# -----------------------------
fig, axes = plt.subplots(len(EMPS_PARAMETERS), 1, sharex=True, figsize=(8, 8),
                         layout="constrained")
for j, (ax, p) in enumerate(zip(axes, EMPS_PARAMETERS, strict=True)):
    for name, run in out["runs"].items():
        ax.plot(out["time"], run.theta[:, j], label=name)
    ax.axhline(summary["reference"][p], color="k", ls="--", label="published IDIM-LS")
    ax.set_ylabel(p)
# one legend below the panels, where it covers no data
fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=4)
axes[-1].set_xlabel("t [s]")
fig.suptitle("EMPS: online estimates on real measurements")
