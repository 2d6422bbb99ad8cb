"""
Hopfield network against the gradient law on the paper's manipulator
=====================================================================

Section 5.1 of the paper: a single-link manipulator
``x'' = theta1 sin x + theta2 x' + theta3 u`` whose parameters change during the run.
This example runs the shortened ("quick") version of the comparison scenario with the
registry's comparison defaults for the Hopfield network and the gradient law, and scores
them per segment between the parameter changes. ``hopfield-id compare manipulator --quick
--estimators hopfield,gradient`` runs the same study and writes its tables and figures.
"""

# %%
# The scenario and the comparison
# -------------------------------
import matplotlib.pyplot as plt

from hopfield_id import compare, get_scenario

scenario = get_scenario("manipulator", quick=True)
print(scenario.model.linear_regression().A_symbolic, scenario.t_end, "s")
result = compare(scenario, ["hopfield", "gradient"], timing_repeats=1)
print("main settings:", result.chosen)

# %%
# Metrics
# -------
# One column per estimator: errors are divided by the box half width, per segment between
# the scenario's events (see [`hopfield_id.studies.comparison.score`][]).
# ``rms_seg{i}_<parameter>`` is the RMS error in segment i, ``settling_s_ev{i}`` the time to
# enter a ±5 % band after event i.
metrics = result.to_pandas().set_index("estimator").T
print(metrics.to_string(float_format=lambda v: f"{v:.4g}"))

# %%
# The estimates against the truth
# -------------------------------
est = result.estimation
names = scenario.parameter_names
fig, axes = plt.subplots(len(names), 1, sharex=True, figsize=(8, 7), layout="constrained")
for j, (ax, p) in enumerate(zip(axes, names, strict=True)):
    ax.plot(est.t, est.theta_true[:, j], "k--", label="true")
    for name, run in est.estimates.items():
        ax.plot(est.t, run.theta[:, j], label=name)
    ax.set_ylabel(p)
# one legend below the panels, where it covers no data
fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=4)
axes[-1].set_xlabel("t [s]")
fig.suptitle("manipulator (quick): Hopfield network and gradient law")
