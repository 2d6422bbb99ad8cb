"""Parameter axes carry the model file's units; box and event lines are in the legends."""

from __future__ import annotations

from pathlib import Path

from hopfield_id import (
    Hopfield,
    Multisine,
    PiecewiseConstant,
    load_model,
    measure,
    replay,
    simulate_plant,
)
from hopfield_id.report.estimate import plot_estimates
from hopfield_id.report.figures import parameter_axis_label, plot_parameters

MSD = Path(__file__).resolve().parents[1] / "examples" / "msd.toml"


def _result():
    model = load_model(MSD)
    truth = PiecewiseConstant((1.0,), ((5.0, 0.8, 1.5), (6.0, 0.8, 1.5)))
    plant = simulate_plant(model, theta=truth, inputs={"F": Multisine((0.5, 1.1), 2.0)},
                           x0=[0.0, 0.0], t_end=2.0, sample_period=0.01)
    net = Hopfield(beta=1.0, lower=model.box.lower, upper=model.box.upper,
                   theta0=model.theta_nominal)
    return model, replay({"hopfield": net}, measure(plant, snr_db=None))


def test_axis_label_has_the_unit_of_the_model_file() -> None:
    model = load_model(MSD)
    assert parameter_axis_label(model, 0) == "k [N/(m kg)]"
    assert parameter_axis_label(model, 1) == "c [1/s]"


def test_estimate_figures_label_units_boxes_and_changes() -> None:
    model, result = _result()
    fig = plot_estimates(result, "hopfield")
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels == ["k [N/(m kg)]", "c [1/s]", "b [1/kg]"]
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "box bounds" in legend
    fig = plot_parameters(result, None, bounds=(model.box.lower, model.box.upper),
                          change_times=(1.0,))
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert {"true", "hopfield", "box bound", "parameter change"} <= set(legend)
    assert fig.axes[2].get_ylabel() == "b [1/kg]"


def test_many_parameters_get_one_summary_figure() -> None:
    from hopfield_id import model_from_toml_text
    from hopfield_id.report.estimate import MAX_PANELS, parameter_group

    n = MAX_PANELS + 2
    params = "\n".join(f"a{i} = {{nominal = 1.0, lower = 0.0, upper = 3.0}}"
                       for i in range(1, n + 1))
    rhs = " + ".join(f"a{i}*sin({i}*u)" for i in range(1, n + 1))
    model = model_from_toml_text(f'name = "many"\nstates = ["x"]\ninputs = ["u"]\n'
                                 f'[parameters]\n{params}\n[equations]\nx = "{rhs} - x"\n')
    plant = simulate_plant(model, theta=PiecewiseConstant((), ((1.5,) * n,)),
                           inputs={"u": Multisine((0.3, 0.7, 1.3), 2.0)}, x0=[0.0],
                           t_end=1.0, sample_period=0.01)
    net = Hopfield(beta=1.0, lower=model.box.lower, upper=model.box.upper,
                   theta0=model.theta_nominal)
    result = replay({"hopfield": net}, measure(plant, snr_db=None))
    fig = plot_estimates(result, "hopfield")
    assert len(fig.axes) == 2                      # not one panel per parameter
    bars = fig.axes[1]
    ticks = [t.get_text() for t in bars.get_xticklabels()]
    assert sorted(ticks) == sorted(model.parameter_names)
    assert len(bars.patches) == n
    assert [parameter_group(p) for p in ("Izz1R", "mx12", "fv3", "m_p", "k")] == [
        "1", "12", "3", "payload", "other"]


def test_sweep_tick_labels_are_honest() -> None:
    from hopfield_id.report.sweep import tick_labels

    assert tick_labels([0.99, 0.999, 0.9999, 1.0]) == ["0.99", "0.999", "0.9999", "1"]
    assert tick_labels([1e-3, 3.16e-3, 0.01]) == ["0.001", "0.00316", "0.01"]
    assert tick_labels([12345.0, 12346.0]) == ["12345", "12346"]
