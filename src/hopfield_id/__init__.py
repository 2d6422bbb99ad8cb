"""hopfield-id: online gray-box parameter estimation with Hopfield neural networks.

Reference: M. Atencia, G. Joya, F. Sandoval, "Gray box identification with Hopfield
neural networks", Revista Investigación Operacional (about 2004).

The package is layered along the pipeline, each layer importing only the ones before it:
``model`` (gray-box models, model files, compiled regressions) → ``data`` (recordings,
derivatives, the measured :class:`Record`) → ``estimators`` (frozen settings + explicit
state, one compiled step) → ``simulation`` (``simulate_plant -> measure -> replay``,
batches, streaming) → ``studies`` (scenarios, comparisons, sweeps, real-data examples) →
``report`` (figures and tables) → ``paper`` (the reproductions) → ``cli``. Everything a
user needs is importable from here.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._version import __version__

if TYPE_CHECKING:
    from .control import (
        ComputedTorque,
        MechanicalStructure,
        MultisineReference,
        SlotineLi,
        controller_system,
        estimator_system,
        pd_gains,
        sliding_gains,
    )
    from .data import (
        Record,
        Recording,
        StateVariableFilter,
        butterworth_derivatives,
        data_path,
        load_recording,
        savgol_derivatives,
    )
    from .data.assemble import DerivativeSettings, record_from_file, record_from_recording
    from .errors import (
        BoxWarning,
        DataError,
        ExpressionError,
        HopfieldIDError,
        IdentifiabilityWarning,
        ModelError,
        ModelFileError,
        NonlinearParameterError,
        SettingError,
    )
    from .estimators import (
        AbstractEstimator,
        AbstractSignalEstimator,
        BatchRun,
        BoundedGainLS,
        BoxLeastSquares,
        ContinuousLS,
        EstimatorRun,
        ExtendedKalmanFilter,
        FilteredHopfield,
        Gradient,
        HighOrderHopfield,
        Hopfield,
        KalmanFilter,
        NonlinearGradient,
        NormalizedGradient,
        ProjectedRLS,
        RecursiveLeastSquares,
        SlidingWindowLS,
        recommended_estimator,
        run_batch,
    )
    from .estimators.registry import ESTIMATORS, EstimatorEntry, Problem, get_entry
    from .model import (
        BUILTIN_MODELS,
        GrayBoxModel,
        LinearRegression,
        ModelFile,
        Parameter,
        ParameterBox,
        RegressionSamples,
        get_model,
        load_model,
        load_model_file,
        model_from_toml_text,
        resolve_model,
    )
    from .model.weights import NetworkWeights, network_weights
    from .progress import Progress
    from .signals import (
        PRBS,
        Chirp,
        Constant,
        Gated,
        Multisine,
        ParameterRamp,
        PiecewiseConstant,
        Ramp,
        Shifted,
        Signal,
        Sine,
        Step,
        Sum,
        crest_factor,
        schroeder_phases,
    )
    from .simulation import (
        EstimationResult,
        OnlineEstimator,
        PlantRecord,
        cosimulate,
        measure,
        noise_std_for_snr,
        replay,
        simulate_plant,
    )
    from .simulation.closed_loop import (
        AbstractController,
        AbstractPlant,
        AbstractSampledPlant,
        ClosedLoopResult,
        GrayBoxPlant,
        simulate_closed_loop,
    )
    from .simulation.online import RegressionModel
    from .studies.comparison import ComparisonResult, compare
    from .studies.diagnostics import Diagnostics, diagnose
    from .studies.scenarios import Scenario, get_scenario, load_scenario_file
    from .studies.validation import validate

# Names are imported on first use (``import hopfield_id`` stays cheap, a command pays only
# for what it touches); the table below is the public API, checked by
# tests/test_public_api.py.
_LAZY: dict[str, str] = {
    # hopfield_id.data
    "Record": "hopfield_id.data",
    "Recording": "hopfield_id.data",
    "StateVariableFilter": "hopfield_id.data",
    "butterworth_derivatives": "hopfield_id.data",
    "data_path": "hopfield_id.data",
    "load_recording": "hopfield_id.data",
    "savgol_derivatives": "hopfield_id.data",
    # hopfield_id.errors
    "BoxWarning": "hopfield_id.errors",
    "DataError": "hopfield_id.errors",
    "ExpressionError": "hopfield_id.errors",
    "HopfieldIDError": "hopfield_id.errors",
    "IdentifiabilityWarning": "hopfield_id.errors",
    "ModelError": "hopfield_id.errors",
    "ModelFileError": "hopfield_id.errors",
    "NonlinearParameterError": "hopfield_id.errors",
    "SettingError": "hopfield_id.errors",
    # hopfield_id.estimators
    "AbstractEstimator": "hopfield_id.estimators",
    "AbstractSignalEstimator": "hopfield_id.estimators",
    "BatchRun": "hopfield_id.estimators",
    "BoundedGainLS": "hopfield_id.estimators",
    "BoxLeastSquares": "hopfield_id.estimators",
    "ContinuousLS": "hopfield_id.estimators",
    "EstimatorRun": "hopfield_id.estimators",
    "ExtendedKalmanFilter": "hopfield_id.estimators",
    "FilteredHopfield": "hopfield_id.estimators",
    "Gradient": "hopfield_id.estimators",
    "HighOrderHopfield": "hopfield_id.estimators",
    "Hopfield": "hopfield_id.estimators",
    "KalmanFilter": "hopfield_id.estimators",
    "NonlinearGradient": "hopfield_id.estimators",
    "NormalizedGradient": "hopfield_id.estimators",
    "ProjectedRLS": "hopfield_id.estimators",
    "RecursiveLeastSquares": "hopfield_id.estimators",
    "SlidingWindowLS": "hopfield_id.estimators",
    "recommended_estimator": "hopfield_id.estimators",
    "run_batch": "hopfield_id.estimators",
    # hopfield_id.estimators.registry
    "ESTIMATORS": "hopfield_id.estimators.registry",
    "EstimatorEntry": "hopfield_id.estimators.registry",
    "Problem": "hopfield_id.estimators.registry",
    # hopfield_id.model
    "BUILTIN_MODELS": "hopfield_id.model",
    "GrayBoxModel": "hopfield_id.model",
    "LinearRegression": "hopfield_id.model",
    "ModelFile": "hopfield_id.model",
    "Parameter": "hopfield_id.model",
    "ParameterBox": "hopfield_id.model",
    "RegressionSamples": "hopfield_id.model",
    "get_model": "hopfield_id.model",
    "load_model": "hopfield_id.model",
    "load_model_file": "hopfield_id.model",
    "model_from_toml_text": "hopfield_id.model",
    "resolve_model": "hopfield_id.model",
    # hopfield_id.model.weights
    "NetworkWeights": "hopfield_id.model.weights",
    "network_weights": "hopfield_id.model.weights",
    # hopfield_id.signals
    "Constant": "hopfield_id.signals",
    "Gated": "hopfield_id.signals",
    "Multisine": "hopfield_id.signals",
    "ParameterRamp": "hopfield_id.signals",
    "PiecewiseConstant": "hopfield_id.signals",
    "Ramp": "hopfield_id.signals",
    "Shifted": "hopfield_id.signals",
    "Signal": "hopfield_id.signals",
    "Sine": "hopfield_id.signals",
    "Step": "hopfield_id.signals",
    "Sum": "hopfield_id.signals",
    "crest_factor": "hopfield_id.signals",
    "schroeder_phases": "hopfield_id.signals",
    # hopfield_id.simulation
    "EstimationResult": "hopfield_id.simulation",
    "OnlineEstimator": "hopfield_id.simulation",
    "PlantRecord": "hopfield_id.simulation",
    "cosimulate": "hopfield_id.simulation",
    "measure": "hopfield_id.simulation",
    "noise_std_for_snr": "hopfield_id.simulation",
    "replay": "hopfield_id.simulation",
    "simulate_plant": "hopfield_id.simulation",
    # hopfield_id.studies.comparison
    "ComparisonResult": "hopfield_id.studies.comparison",
    "compare": "hopfield_id.studies.comparison",
    # hopfield_id.studies.scenarios
    "Scenario": "hopfield_id.studies.scenarios",
    "get_scenario": "hopfield_id.studies.scenarios",
    "load_scenario_file": "hopfield_id.studies.scenarios",
    "PRBS": "hopfield_id.signals",
    "Chirp": "hopfield_id.signals",
    "Progress": "hopfield_id.progress",
    "diagnose": "hopfield_id.studies.diagnostics",
    "Diagnostics": "hopfield_id.studies.diagnostics",
    "validate": "hopfield_id.studies.validation",
    "record_from_file": "hopfield_id.data.assemble",
    "record_from_recording": "hopfield_id.data.assemble",
    "DerivativeSettings": "hopfield_id.data.assemble",
    "get_entry": "hopfield_id.estimators.registry",
    "RegressionModel": "hopfield_id.simulation.online",
    "ComputedTorque": "hopfield_id.control",
    "MechanicalStructure": "hopfield_id.control",
    "MultisineReference": "hopfield_id.control",
    "SlotineLi": "hopfield_id.control",
    "controller_system": "hopfield_id.control",
    "estimator_system": "hopfield_id.control",
    "pd_gains": "hopfield_id.control",
    "sliding_gains": "hopfield_id.control",
    "AbstractController": "hopfield_id.simulation.closed_loop",
    "AbstractPlant": "hopfield_id.simulation.closed_loop",
    "AbstractSampledPlant": "hopfield_id.simulation.closed_loop",
    "ClosedLoopResult": "hopfield_id.simulation.closed_loop",
    "GrayBoxPlant": "hopfield_id.simulation.closed_loop",
    "simulate_closed_loop": "hopfield_id.simulation.closed_loop",
}

#: Names of the optional robots extra (Pinocchio), imported on first use so that the
#: package imports without it.
OPTIONAL_NAMES: dict[str, str] = {
    # One ComputedTorque serves gray-box models and robots; the old robot name stays.
    "RobotComputedTorque": "hopfield_id.control.computed_torque:ComputedTorque",
    **{name: f"hopfield_id.robots:{name}"
       for name in ("ExcitationResult", "FourierTrajectory", "JointLimits", "PayloadBounds",
                    "RobotModel", "example_robot_names", "example_robot_urdf",
                    "optimise_excitation")},
    "MeasurementNoise": "hopfield_id.simulation.measure:MeasurementNoise",
    **{name: f"hopfield_id.simulation.robot_plant:{name}"
       for name in ("PayloadChange", "RobotPlant", "simulate_robot")},
    # Robots on the one interface (the modules import without Pinocchio, their functions
    # need it).
    **{name: f"hopfield_id.simulation.robot_record:{name}"
       for name in ("RobotRecord", "robot_record")},
    **{name: f"hopfield_id.data.robot_files:{name}"
       for name in ("RobotFile", "RobotSpec", "load_robot_file", "resolve_robot",
                    "robot_record_from_file")},
    **{name: f"hopfield_id.studies.robot_scenarios:{name}"
       for name in ("PandaSetup", "RobotScenario")},
    "run_panda": "hopfield_id.studies.robot_example:run_panda",
}


__all__ = [
    "BUILTIN_MODELS",
    "ESTIMATORS",
    "PRBS",
    "AbstractController",
    "AbstractEstimator",
    "AbstractPlant",
    "AbstractSampledPlant",
    "AbstractSignalEstimator",
    "BatchRun",
    "BoundedGainLS",
    "BoxLeastSquares",
    "BoxWarning",
    "Chirp",
    "ClosedLoopResult",
    "ComparisonResult",
    "ComputedTorque",
    "Constant",
    "ContinuousLS",
    "DataError",
    "DerivativeSettings",
    "Diagnostics",
    "EstimationResult",
    "EstimatorEntry",
    "EstimatorRun",
    "ExpressionError",
    "ExtendedKalmanFilter",
    "FilteredHopfield",
    "Gated",
    "Gradient",
    "GrayBoxModel",
    "GrayBoxPlant",
    "HighOrderHopfield",
    "Hopfield",
    "HopfieldIDError",
    "IdentifiabilityWarning",
    "KalmanFilter",
    "LinearRegression",
    "MechanicalStructure",
    "ModelError",
    "ModelFile",
    "ModelFileError",
    "Multisine",
    "MultisineReference",
    "NetworkWeights",
    "NonlinearGradient",
    "NonlinearParameterError",
    "NormalizedGradient",
    "OnlineEstimator",
    "Parameter",
    "ParameterBox",
    "ParameterRamp",
    "PiecewiseConstant",
    "PlantRecord",
    "Problem",
    "Progress",
    "ProjectedRLS",
    "Ramp",
    "Record",
    "Recording",
    "RecursiveLeastSquares",
    "RegressionModel",
    "RegressionSamples",
    "Scenario",
    "SettingError",
    "Shifted",
    "Signal",
    "Sine",
    "SlidingWindowLS",
    "SlotineLi",
    "StateVariableFilter",
    "Step",
    "Sum",
    "__version__",
    "butterworth_derivatives",
    "compare",
    "controller_system",
    "cosimulate",
    "crest_factor",
    "data_path",
    "diagnose",
    "estimator_system",
    "get_entry",
    "get_model",
    "get_scenario",
    "load_model",
    "load_model_file",
    "load_recording",
    "load_scenario_file",
    "measure",
    "model_from_toml_text",
    "network_weights",
    "noise_std_for_snr",
    "pd_gains",
    "recommended_estimator",
    "record_from_file",
    "record_from_recording",
    "replay",
    "resolve_model",
    "run_batch",
    "savgol_derivatives",
    "schroeder_phases",
    "simulate_closed_loop",
    "simulate_plant",
    "sliding_gains",
    "validate",
]


def __getattr__(name: str) -> Any:
    where = _LAZY.get(name) or OPTIONAL_NAMES.get(name)
    if where is None:
        raise AttributeError(f"module 'hopfield_id' has no attribute {name!r}")
    module, _, attribute = where.partition(":")
    value = getattr(importlib.import_module(module), attribute or name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY, *OPTIONAL_NAMES})
