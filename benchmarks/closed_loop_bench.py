"""Per-sample cost of the closed loop (issue 15): ``python closed_loop_bench.py``.

The Section 5.1 manipulator under certainty-equivalence computed torque with the Hopfield
network in the loop (1 ms samples, 4 RK4 sub-steps), measured in one process:

* **baseline**: a bare per-sample ``Hopfield.update()`` loop on the same regression
  samples (benchmark B2's quantity); every other number is also given as a ratio to it;
* the whole loop, :func:`~hopfield_id.simulation.simulate_closed_loop`, per sample, with
  the Hopfield network, the gradient law and RLS, and with Slotine-Li (no estimator);
* its parts, called as the loop calls them: the controller's ``command``, the estimate
  read-out plus ``update``, the measured row plus its regression sample, the plant step;
* the plant step written in NumPy instead of the compiled RK4 (why the step is compiled);
* the compiled open-loop replay ``run()`` per sample (what a loop cannot use: the plant
  depends on the estimate);
* the same diagram simulated by python-control's ``input_output_response``.

Measurements are interleaved in rounds, each keeps its best round, so load from other jobs
on a shared machine disturbs them alike. ``--quick`` shortens the runs; ``--json PATH``
writes the numbers.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))
sys.path.insert(0, str(HERE))
from _timing import best_of  # noqa: E402

from hopfield_id import Gradient, Hopfield, RecursiveLeastSquares  # noqa: E402
from hopfield_id.control import (  # noqa: E402
    ComputedTorque,
    MultisineReference,
    SlotineLi,
    controller_system,
    estimator_system,
)
from hopfield_id.simulation.closed_loop import GrayBoxPlant, simulate_closed_loop  # noqa: E402
from hopfield_id.studies.scenarios import ManipulatorSetup  # noqa: E402

TS = 1e-3
SUBSTEPS = 4


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs, a smoke test")
    parser.add_argument("--json", type=Path, help="also write the results to this file")
    args = parser.parse_args(argv)
    t_end = 2.0 if args.quick else 10.0
    rounds = 2 if args.quick else 5

    setup = ManipulatorSetup()
    model = setup.model()
    thn = setup.theta_nominal
    ref = MultisineReference(frequencies_hz=(0.15, 0.4, 0.9), amplitudes=(0.6, 0.3, 0.15),
                             phases=(0.0, 1.0, 2.0))
    q0, qd0, _ = ref.evaluate(0.0)
    x0 = [float(q0[0]), float(qd0[0])]
    plant = GrayBoxPlant(model, theta=setup.theta_schedule(), substeps=SUBSTEPS)
    ce = ComputedTorque(model=model, trajectory=ref, bandwidth=10.0, damping=1.0)
    ests = {
        "hopfield": Hopfield(beta=1.0, lower=setup.lower, upper=setup.upper, theta0=thn),
        "gradient": Gradient(gain=100.0, theta0=thn),
        "rls": RecursiveLeastSquares(forgetting_factor=0.999, initial_covariance=10.0,
                                     covariance_bound=1e4, theta0=thn),
    }
    sl = SlotineLi(model=model, trajectory=ref, bandwidth=10.0, damping=1.0,
                   adaptation_gain=(100.0, 10.0, 10.0), theta0=thn)
    hop = ests["hopfield"]

    def loop(est: Any, controller: Any = ce) -> Any:
        return simulate_closed_loop(plant, controller, est, x0=x0, t_end=t_end,
                                    sample_period=TS)

    run = loop(hop)  # warm every compiled function; its record feeds the part timings
    N = run.t.size
    A, y, X, U = run.record.A, run.record.y, run.states, run.inputs
    sampled = plant.sample(run.t)

    def bare_update() -> None:
        z = hop.init()
        for k in range(N):
            z = hop.update(z, A[k, 0], float(y[k, 0]), TS)

    def estimator_part() -> None:
        z = hop.init()
        for k in range(N):
            hop.theta(z)
            z = hop.update(z, A[k, 0], float(y[k, 0]), TS)

    theta_hat = run.estimates.theta
    c0 = ce.init()

    def controller_part() -> None:
        for k in range(N):
            ce.command(c0, float(run.t[k]), X[k], theta_hat[k], TS)

    def measurement_part() -> None:
        for k in range(N):
            plant.regression_sample(sampled.signals(k, X[k], U[k]))

    def plant_part() -> None:
        for k in range(N - 1):
            sampled.advance(k, X[k], U[k])

    f = model.rhs.scalar
    th_k = sampled.theta

    def numpy_plant_step() -> None:
        # The same RK4 in NumPy, one rhs call per stage (what the compiled step replaces).
        h = TS / SUBSTEPS
        arg = np.empty(6)
        out = np.empty(2)

        def d(x: np.ndarray, u: np.ndarray, th: np.ndarray) -> np.ndarray:
            arg[:2] = x
            arg[2:3] = u
            arg[3:] = th
            f(arg, out)
            return out.copy()

        for k in range(N - 1):
            x, u, th = X[k], U[k], th_k[k]
            for _ in range(SUBSTEPS):
                k1 = d(x, u, th)
                k2 = d(x + 0.5 * h * k1, u, th)
                k3 = d(x + 0.5 * h * k2, u, th)
                k4 = d(x + h * k3, u, th)
                x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def replay_run() -> None:
        hop.run(A, y, TS)

    tasks: dict[str, Callable[[], Any]] = {
        "baseline_update": bare_update,
        "loop_ce_hopfield": lambda: loop(hop),
        "loop_ce_gradient": lambda: loop(ests["gradient"]),
        "loop_ce_rls": lambda: loop(ests["rls"]),
        "loop_slotine_li": lambda: loop(None, sl),
        "part_controller": controller_part,
        "part_estimator_theta_update": estimator_part,
        "part_measurement_regression": measurement_part,
        "part_plant_step_compiled": plant_part,
        "plant_step_numpy": numpy_plant_step,
        "replay_run": replay_run,
    }
    best = dict.fromkeys(tasks, float("inf"))
    for _ in range(rounds):
        for name, fn in tasks.items():
            best[name] = min(best[name], best_of(fn, 1))

    # python-control: the same diagram (its own plant, our estimator and controller).
    import control as ct

    def deriv(x: np.ndarray, u: float, th: np.ndarray) -> np.ndarray:
        out = np.empty(2)
        f(np.array([x[0], x[1], u, *th]), out)
        return out

    schedule = setup.theta_schedule()

    def p_update(t: float, x: np.ndarray, v: np.ndarray, params: Any) -> np.ndarray:
        h, th = TS / SUBSTEPS, schedule(t + 0.5 * TS)
        for _ in range(SUBSTEPS):
            k1 = deriv(x, v[0], th)
            k2 = deriv(x + 0.5 * h * k1, v[0], th)
            k3 = deriv(x + 0.5 * h * k2, v[0], th)
            k4 = deriv(x + h * k3, v[0], th)
            x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return x

    def p_out(t: float, x: np.ndarray, v: np.ndarray, params: Any) -> np.ndarray:
        return np.array([x[0], x[1], deriv(x, v[0], schedule(t))[1]])

    pc_plant = ct.nlsys(p_update, p_out, inputs=["u"], outputs=["x", "xdot", "xddot"],
                        states=2, dt=TS, name="plant")
    diagram = ct.interconnect(
        [pc_plant, estimator_system(hop, model, TS),
         controller_system(ce, TS, parameter_names=model.parameter_names)],
        inplist=[], inputs=[], outlist=["hopfield.theta3"], outputs=["theta3"])
    n_pc = min(N, 1001)
    t_pc = run.t[:n_pc]
    pc = best_of(lambda: ct.input_output_response(
        diagram, t_pc, np.zeros((0, n_pc)), initial_state=np.concatenate([x0, hop.init()])),
        1 if args.quick else 2)

    us = {k: v / N * 1e6 for k, v in best.items()}
    us["python_control_input_output_response"] = pc / n_pc * 1e6
    base = us["baseline_update"]
    result = {
        "samples": N, "sample_period": TS, "substeps": SUBSTEPS,
        "us_per_sample": us,
        "ratio_to_baseline_update": {k: v / base for k, v in us.items()},
        "loop_overhead_us": us["loop_ce_hopfield"] - sum(
            us[k] for k in ("part_controller", "part_estimator_theta_update",
                            "part_measurement_regression", "part_plant_step_compiled")),
    }
    width = max(map(len, us))
    print(f"per-sample cost, {N} samples of {TS * 1e3:g} ms, best of {rounds} rounds")
    for k, v in us.items():
        print(f"  {k:<{width}}  {v:9.2f} us   {v / base:7.2f} x baseline update")
    print(f"  {'loop overhead (loop - parts)':<{width}}  {result['loop_overhead_us']:9.2f} us")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
