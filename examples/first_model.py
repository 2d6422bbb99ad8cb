"""
A first model: a mass-spring-damper from a model file
=====================================================

Load the model file ``examples/msd.toml`` (stiffness ``k``, damping ``c`` and inverse mass
``b`` of ``q'' = -k q - c q' + b F``), simulate the true plant with the library's pipeline
``simulate_plant -> measure -> replay``, and track the parameters with the paper's Hopfield
network and with recursive least squares. The inverse mass drops at 20 s.
"""

# %%
# The model file
# --------------
# A model file declares states, inputs, parameters with their box and the equations.
# It is parsed safely (never run as Python) into a [`GrayBoxModel`][hopfield_id.model.GrayBoxModel].
from pathlib import Path

import matplotlib.pyplot as plt

from hopfield_id import (
    Hopfield,
    Multisine,
    PiecewiseConstant,
    RecursiveLeastSquares,
    load_model,
    measure,
    replay,
    simulate_plant,
)

# The folder of this script (the docs build runs it from there, without ``__file__``).
HERE = Path(globals().get("__file__", "first_model.py")).resolve().parent
model = load_model(HERE / "msd.toml")
print(model.parameter_names, model.box.lower, model.box.upper)
print(model.linear_regression().A_symbolic)

# %%
# Simulate and measure
# --------------------
# The true parameters change at 20 s; the force is a three-tone multisine. ``measure``
# adds white noise at 30 dB SNR to every signal that is not an input.
truth = PiecewiseConstant(times=(20.0,), values=((5.0, 0.8, 1.5), (5.0, 0.8, 0.9)))
plant = simulate_plant(model, theta=truth,
                       inputs={"F": Multisine(frequencies=(0.2, 0.5, 1.1), amplitudes=2.0)},
                       x0=[0.0, 0.0], t_end=40.0, sample_period=1e-3)
record = measure(plant, snr_db=30.0, seed=1)

# %%
# Two estimators on the same record
# ---------------------------------
# No setting that decides the result has a default: β of the network, the forgetting
# factor and initial covariance of RLS are chosen here.
theta0 = model.theta_nominal
estimators = {
    "hopfield": Hopfield(beta=1.0, lower=model.box.lower, upper=model.box.upper,
                         theta0=theta0),
    "rls": RecursiveLeastSquares(forgetting_factor=0.999, initial_covariance=1e3,
                                 covariance_bound=1e5, theta0=theta0),
}
result = replay(estimators, record)
for name, run in result.estimates.items():
    print(name, run.theta[-1].round(3))

# %%
# The estimates against the truth
# -------------------------------
fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 7), layout="constrained")
for j, (ax, p) in enumerate(zip(axes, model.parameter_names, strict=True)):
    ax.plot(result.t, result.theta_true[:, j], "k--", label="true")
    for name, run in result.estimates.items():
        ax.plot(result.t, run.theta[:, j], label=name)
    ax.axhspan(model.box.lower[j], model.box.upper[j], color="0.9", zorder=0)
    ax.set_ylabel(p)
# one legend below the panels, where it covers no data
fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=4)
axes[-1].set_xlabel("t [s]")
fig.suptitle("msd.toml: Hopfield network and RLS (grey: the box)")

# %%
# Every result has named columns
# ------------------------------
table = result.to_dataframe()
print(list(table.columns)[:12])
