"""hopfield-id: online gray-box parameter estimation with Hopfield neural networks.

Reference: M. Atencia, G. Joya, F. Sandoval, "Gray box identification with Hopfield
neural networks", Revista Investigación Operacional (about 2004).

The package is layered along the pipeline, each layer importing only the ones before it:
``model`` (gray-box models, model files, compiled regressions) → ``data`` (recordings,
derivatives, the measured [`Record`][hopfield_id.data.Record]) → ``estimators`` (frozen settings +
explicit
state, one compiled step) → ``simulation`` (``simulate_plant -> measure -> replay``,
batches, streaming) → ``studies`` (scenarios, comparisons, sweeps, real-data examples) →
``report`` (figures and tables) → ``paper`` (the reproductions) → ``cli``. Everything a
user needs is importable from here.
"""

import importlib as _importlib

from ._version import __version__

#: Every public name, by the module it is imported from (on first use: ``import
#: hopfield_id`` stays cheap, a command pays only for what it touches). ``__all__`` is
#: these names; tests/test_public_api.py checks that each is real and that every name
#: the docs and the examples import is here or in a documented module.
_PUBLIC: dict[str, tuple[str, ...]] = {
    "hopfield_id.model": (
        "BUILTIN_MODELS", "get_model", "GrayBoxModel", "LinearRegression", "load_model",
        "load_model_file", "model_from_toml_text", "ModelFile", "Parameter", "ParameterBox",
        "RegressionSamples", "resolve_model",
    ),
    "hopfield_id.model.weights": (
        "network_weights", "NetworkWeights",
    ),
    "hopfield_id.signals": (
        "Chirp", "Constant", "crest_factor", "Gated", "Multisine", "ParameterRamp",
        "PiecewiseConstant", "PRBS", "Ramp", "schroeder_phases", "Shifted", "Signal", "Sine",
        "Step", "Sum",
    ),
    "hopfield_id.data": (
        "butterworth_derivatives", "data_path", "load_recording", "Record", "Recording",
        "savgol_derivatives", "StateVariableFilter",
    ),
    "hopfield_id.data.assemble": (
        "DerivativeSettings", "record_from_file", "record_from_recording",
    ),
    "hopfield_id.data.joint_logs": (
        "JointLog", "read_joint_bag", "read_joint_csv", "read_joint_text_log", "write_joint_bag",
    ),
    "hopfield_id.estimators": (
        "AbstractEstimator", "AbstractSignalEstimator", "BatchRun", "BoundedGainLS",
        "BoxLeastSquares", "ContinuousLS", "EstimatorRun", "ExtendedKalmanFilter",
        "FilteredHopfield", "Gradient", "HighOrderHopfield", "Hopfield", "KalmanFilter",
        "NonlinearGradient", "NormalizedGradient", "ProjectedRLS", "recommended_estimator",
        "RecursiveLeastSquares", "run_batch", "SlidingWindowLS",
    ),
    "hopfield_id.estimators.consistent": (
        "PhysicallyConsistentLS",
    ),
    "hopfield_id.estimators._stream": (
        "Stream",
    ),
    "hopfield_id.estimators.registry": (
        "EstimatorEntry", "ESTIMATORS", "get_entry", "Problem",
    ),
    "hopfield_id.simulation": (
        "cosimulate", "EstimationResult", "measure", "noise_std_for_snr", "OnlineEstimator",
        "PlantRecord", "replay", "simulate_plant",
    ),
    "hopfield_id.simulation.online": (
        "RegressionModel",
    ),
    "hopfield_id.simulation.closed_loop": (
        "AbstractController", "AbstractPlant", "AbstractSampledPlant", "ClosedLoopResult",
        "GrayBoxPlant", "simulate_closed_loop",
    ),
    "hopfield_id.control": (
        "ComputedTorque", "controller_system", "estimator_system", "MechanicalStructure",
        "MultisineReference", "pd_gains", "sliding_gains", "SlotineLi", "system_initial_state",
        "system_response",
    ),
    "hopfield_id.studies.scenarios": (
        "get_scenario", "load_scenario_file", "Scenario",
    ),
    "hopfield_id.studies.comparison": (
        "compare", "ComparisonResult",
    ),
    "hopfield_id.studies.diagnostics": (
        "diagnose", "Diagnostics",
    ),
    "hopfield_id.studies.validation": (
        "validate",
    ),
    "hopfield_id.studies.sweep": (
        "design_from_dict", "expand", "load_design", "run_sweep", "SweepResult",
    ),
    "hopfield_id.report.diagnostics": (
        "diagnostics_text",
    ),
    "hopfield_id.errors": (
        "BoxWarning", "DataError", "ExpressionError", "HopfieldIDError", "IdentifiabilityWarning",
        "ModelError", "ModelFileError", "NonlinearParameterError", "SettingError",
    ),
    "hopfield_id.progress": (
        "Progress",
    ),
}

#: Names of the optional robots extra (Pinocchio), by module; ``name=attribute`` exports a
#: module's ``attribute`` under another name. They are imported on first use, so the
#: package imports without the extra, and are left out of ``__all__`` so that ``from
#: hopfield_id import *`` does too.
_OPTIONAL: dict[str, tuple[str, ...]] = {
    "hopfield_id.robots": (
        "ExcitationResult", "FourierTrajectory", "JointLimits", "PayloadBounds", "RobotModel",
        "example_robot_names", "example_robot_urdf", "optimise_excitation",
    ),
    # One ComputedTorque serves gray-box models and robots; the old robot name stays.
    "hopfield_id.control.computed_torque": ("RobotComputedTorque=ComputedTorque",),
    "hopfield_id.simulation.measure": ("MeasurementNoise",),
    "hopfield_id.simulation.robot_plant": ("PayloadChange", "RobotPlant", "simulate_robot"),
    # Robots on the one interface (the modules import without Pinocchio, their functions
    # need it).
    "hopfield_id.simulation.robot_record": ("RobotRecord", "robot_record"),
    "hopfield_id.data.robot_files": (
        "RobotFile", "RobotSpec", "load_robot_file", "resolve_robot", "robot_record_from_file",
    ),
    "hopfield_id.studies.robot_scenarios": ("PandaSetup", "RobotScenario"),
    "hopfield_id.studies.robot_example": ("run_panda",),
}

#: Public name -> module it is imported from.
_LAZY: dict[str, str] = {name: module for module, names in _PUBLIC.items() for name in names}
#: Optional name -> ``module:attribute``.
OPTIONAL_NAMES: dict[str, str] = {
    entry.partition("=")[0]: f"{module}:{entry.partition('=')[2] or entry}"
    for module, entries in _OPTIONAL.items() for entry in entries
}

__all__ = ["__version__", *sorted(_LAZY)]


def __getattr__(name: str) -> object:
    where = OPTIONAL_NAMES.get(name) or _LAZY.get(name)
    if where is None:
        raise AttributeError(f"module 'hopfield_id' has no attribute {name!r}")
    module, _, attribute = where.partition(":")
    value = getattr(_importlib.import_module(module), attribute or name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*__all__, *OPTIONAL_NAMES, "OPTIONAL_NAMES"})
