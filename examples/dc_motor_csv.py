"""
Tutorial: identify your own model from a CSV file (DC motor with Coulomb friction)
==================================================================================

A DC motor driven by its current ``i`` turns at speed ``w``:

    J w' = Kt i - b w - Fc sign(w)

Divided by the inertia ``J`` this is linear in three parameters,
``w' = Kt_J i - b_J w - Fc_J sign(w)``. This example plays both sides: it simulates the
motor to make a CSV file of the kind a data logger writes (time, current, speed; no
acceleration), then identifies the model from that file as a user would, with the Python
API and with ``hopfield-id estimate``, and reads the diagnostics.
"""

# %%
# 1. Write the model file
# -----------------------
# Parameters are declared with a nominal value and a box (what is known before the
# experiment). ``sign`` is one of the functions a model file may use; the model stays
# affine in the parameters, so every estimator applies.
import json
import sys
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from hopfield_id import (
    Hopfield,
    Multisine,
    PiecewiseConstant,
    RecursiveLeastSquares,
    diagnose,
    diagnostics_text,
    load_model_file,
    measure,
    record_from_file,
    replay,
    simulate_plant,
)
from hopfield_id.cli import main as hopfield_id_cli

MODEL = """
name = "dc_motor"
description = "DC motor with viscous and Coulomb friction, w' = Kt_J i - b_J w - Fc_J sign(w)"
states = ["w"]
inputs = ["i"]

[parameters.Kt_J]
nominal = 4.0
lower = 1.0
upper = 10.0
unit = "rad/(s^2 A)"
description = "torque constant over inertia"

[parameters.b_J]
nominal = 1.0
lower = 0.0
upper = 5.0
unit = "1/s"
description = "viscous friction over inertia"

[parameters.Fc_J]
nominal = 5.0
lower = 0.0
upper = 20.0
unit = "rad/s^2"
description = "Coulomb friction over inertia"

[equations]
w = "Kt_J*i - b_J*w - Fc_J*sign(w)"
"""
# The files go to the folder given on the command line (``python dc_motor_csv.py FOLDER``),
# else to a new temporary folder.
work = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="dc_motor_"))
work.mkdir(parents=True, exist_ok=True)
model_path = work / "dc_motor.toml"
model_path.write_text(MODEL)
model = load_model_file(model_path).model
print(model.linear_regression().A_symbolic)

# %%
# 2. Make the data (what your experiment would give you)
# ------------------------------------------------------
# The "true" motor: Kt/J = 5, b/J = 2, Fc/J = 10. The current is a multisine that reverses
# the speed often (friction is only identifiable from speed reversals and different
# speeds). ``simulate_plant`` integrates the plant (fixed-step RK4, chosen automatically
# because ``sign`` is discontinuous); ``measure`` adds white noise at 30 dB SNR to the speed
# (the current is commanded, hence known). The file gets time, current and speed only.
true_theta = (5.0, 2.0, 10.0)
current = Multisine(frequencies=(0.3, 0.7, 1.3, 2.9), amplitudes=3.0)
plant = simulate_plant(model, theta=PiecewiseConstant(times=(), values=(true_theta,)),
                       inputs={"i": current}, x0=[0.0], t_end=20.0, sample_period=1e-3)
measured = measure(plant, snr_db=30.0, noisy_signals=["w"], seed=3)
csv_path = work / "motor.csv"
pd.DataFrame({"t": measured.t, "i": measured.signal("i"),
              "w": measured.signal("w")}).to_csv(csv_path, index=False)
print(pd.read_csv(csv_path).head())
print("wrote", model_path.name, "and", csv_path.name, "in", work.name)

# %%
# 3. Estimate with the Python API
# -------------------------------
# ``record_from_file`` reads the CSV, checks the sampling and computes the missing
# derivative ``wdot`` with a causal state-variable filter (the file has no acceleration).
# The Hopfield network stays inside the box by construction; RLS without forgetting is
# the batch least-squares reference.
record = record_from_file(model, csv_path)
print(record.info)
theta0 = model.theta_nominal
estimators = {
    "hopfield": Hopfield(beta=10.0, lower=model.box.lower, upper=model.box.upper,
                         theta0=theta0),
    "rls": RecursiveLeastSquares(forgetting_factor=1.0, initial_covariance=1e4,
                                 covariance_bound=None, theta0=theta0),
}
result = replay(estimators, record)

# %%
# 4. Read the diagnostics
# -----------------------
# Rank and condition number of the box-scaled information matrix, the weakest direction
# by parameter name, standard deviations (RLS: the sandwich covariance of its
# least-squares problem, right for coloured residuals; Hopfield: none, ``n/a``, since its
# estimate is no least-squares solution before it converges) and saturation against the
# box.
diag = diagnose(record, result.estimates, estimators, warn=False)
print(diagnostics_text(diag, truth=dict(zip(model.parameter_names, true_theta, strict=True))))

# %%
# How β trades speed for bias
# ---------------------------
# β is the slope of the network's ``tanh``: a smaller β is a larger adaptation gain. A
# fast network follows every sample, including the noise that enters the regressors
# ``-w`` and ``-sign(w)`` (the sign of a noisy speed flips near each reversal) and the
# stick phases, where the motor stands still and ``Fc sign(w)`` is not the friction
# torque. RLS without forgetting averages all of it. The final estimates for a few β:
for beta in (0.3, 1.0, 3.0, 10.0):
    net = Hopfield(beta=beta, lower=model.box.lower, upper=model.box.upper, theta0=theta0)
    final = replay({"net": net}, record).estimates["net"].theta[-1]
    print(f"beta = {beta:5.1f}:", ", ".join(
        f"{p} = {v:.3f}" for p, v in zip(model.parameter_names, final, strict=True)))

# %%
# 5. The same from the command line
# ---------------------------------
# ``hopfield-id estimate MODEL DATA --method hopfield --beta 10`` does steps 3 and 4 and
# writes ``estimates.csv``, three figures and ``summary.json`` (here called in-process).
out = work / "estimate"
code = hopfield_id_cli(["estimate", str(model_path), str(csv_path), "--method", "hopfield",
                        "--beta", "10", "--out", str(out), "--no-progress"])
summary = json.loads((out / "summary.json").read_text())
print(code, sorted(summary))
print("final estimate:", summary["final"])

# %%
# The estimates over time
# -----------------------
fig, axes = plt.subplots(4, 1, sharex=True, figsize=(8, 8), layout="constrained")
axes[0].plot(record.t, record.signal("w"), lw=0.6)
axes[0].set_ylabel("w [rad/s]")
for j, ax in enumerate(axes[1:]):
    ax.axhline(true_theta[j], color="k", ls="--", label="true")
    for name, run in result.estimates.items():
        ax.plot(result.t, run.theta[:, j], label=name)
    ax.set_ylabel(model.parameter_names[j])
    ax.set_ylim(model.box.lower[j], model.box.upper[j])
# one legend below the panels, where it covers no data
fig.legend(*axes[1].get_legend_handles_labels(), loc="outside lower center", ncol=4)
axes[-1].set_xlabel("t [s]")
fig.suptitle("DC motor from a CSV file: speed and estimates")
print("RLS final:", np.round(result.estimates["rls"].theta[-1], 3))
