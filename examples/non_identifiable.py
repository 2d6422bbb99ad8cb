"""
Diagnostics of a model the data cannot identify
===============================================

A parameter the record does not excite, or two parameters whose regressors are
proportional, look estimated: the estimator returns a number for each. The
identifiability diagnostics say which. This model has both problems by construction:
``c1`` and ``c2`` multiply the same regressor ``v`` (only their sum is determined), and
``d`` multiplies an input that stays zero during the experiment.
"""

# %%
# A model with a duplicated and an unexcited parameter
# ----------------------------------------------------
import warnings

import matplotlib.pyplot as plt
import numpy as np

from hopfield_id import (
    Constant,
    IdentifiabilityWarning,
    Multisine,
    PiecewiseConstant,
    RecursiveLeastSquares,
    diagnose,
    diagnostics_text,
    measure,
    model_from_toml_text,
    replay,
    simulate_plant,
)

model = model_from_toml_text("""
name = "cart"
states = ["v"]
inputs = ["F", "G"]
parameters.b = { nominal = 1.0, lower = 0.1, upper = 3.0 }
parameters.c1 = { nominal = 0.5, lower = 0.0, upper = 2.0 }
parameters.c2 = { nominal = 0.5, lower = 0.0, upper = 2.0 }
parameters.d = { nominal = 1.0, lower = 0.0, upper = 2.0 }
[equations]
v = "b*F - c1*v - c2*v + d*G"
""", source="cart.toml")
print(model.linear_regression().A_symbolic)

# %%
# Simulate with the second input switched off
# -------------------------------------------
plant = simulate_plant(model, theta=PiecewiseConstant(times=(), values=((1.5, 0.4, 0.6, 1.2),)),
                       inputs={"F": Multisine(frequencies=(0.2, 0.7, 1.9), amplitudes=1.0),
                               "G": Constant(0.0)},
                       x0=[0.0], t_end=20.0, sample_period=1e-3)
record = measure(plant, snr_db=40.0, seed=0)
rls = RecursiveLeastSquares(forgetting_factor=1.0, initial_covariance=1e4,
                            covariance_bound=None, theta0=model.theta_nominal)
result = replay({"rls": rls}, record)

# %%
# The diagnostics
# ---------------
# The information matrix has rank 2 of 4; the weakest directions name ``d`` and the
# difference ``c1 - c2``; the warnings say the same in words.
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always", IdentifiabilityWarning)
    diag = diagnose(record, result.estimates, {"rls": rls})
for w in caught:
    print("warning:", w.message)
print(diagnostics_text(diag, truth={"b": 1.5, "c1": 0.4, "c2": 0.6, "d": 1.2}))

# %%
# What the estimates look like
# ----------------------------
# ``c1`` and ``c2`` settle on values whose sum is right, and ``d`` never moves from its
# start: numbers that look like estimates but are not.
fig, ax = plt.subplots(figsize=(8, 4), layout="constrained")
run = result.estimates["rls"]
for j, p in enumerate(model.parameter_names):
    ax.plot(result.t, run.theta[:, j], label=p)
ax.plot(result.t, run.theta[:, 1] + run.theta[:, 2], "k--", label="c1 + c2 (true 1.0)")
ax.set_ylim(-0.5, 3.0)
ax.set_xlabel("t [s]")
ax.legend(ncol=5, loc="upper right")
ax.set_title("RLS on a model with a duplicated and an unexcited parameter")
print("rank:", diag.identifiability.rank, "eigenvalues:",
      np.round(diag.identifiability.eigenvalues, 6))
