"""EMPS benchmark: loading the bundled records and the published IDIM-LS values.

The Electro-Mechanical Positioning System (Janot, Gautier and Brunot, "Data Set and Reference
Models of EMPS", 2019 Workshop on Nonlinear System Identification Benchmarks) is a prismatic
axis driven in closed loop at 1 kHz. Its inverse dynamic model is linear in
$\\theta = (M, F_v, F_c, \\text{offset})$,

$$
\\tau = g_\\tau\\, v_{ir} = M\\,\\ddot q + F_v\\,\\dot q + F_c \\operatorname{sign}(\\dot q)
+ \\text{offset},
$$

with $q$ the measured motor position ``qm`` and $v_{ir}$ the drive voltage.
The model is the built-in ``emps`` model file (``get_model("emps")``), whose output
equation is this inverse dynamics; the published recipe on it,
`hopfield_id.studies.emps_idim.emps_idim_ls`, is the offline reference an online
estimator should approach, and reproduces the published values.
"""

from __future__ import annotations

from typing import Literal

from ..errors import DataError, SettingError
from .bundled import data_path
from .recordings import Recording, load_recording

__all__ = ["EMPS_CHANNELS", "EMPS_PARAMETERS", "EMPS_PUBLISHED", "RECIPE_BUTTERWORTH_CUTOFF_HZ",
           "RECIPE_BUTTERWORTH_ORDER", "RECIPE_EDGES", "load_emps"]

EMPS_PARAMETERS: tuple[str, ...] = ("M", "Fv", "Fc", "offset")
#: Model signal -> channel of ``load_emps`` (as the model file's ``[channels]``).
EMPS_CHANNELS: dict[str, str] = {"q": "qm", "tau": "force"}
"""Names of $\\theta$, in the column order of the observation matrix."""

EMPS_PUBLISHED: dict[str, float] = {
    "M": 95.1089,
    "Fv": 203.5034,
    "Fc": 20.3935,
    "offset": -3.1648,
    "relative_error": 0.040834,
    "condition_number": 25.9883,
    "pulses_relative_error": 0.059824,
}
"""IDIM-LS values published in EMPS_Description.pdf (§3.4, §4.2); errors as fractions."""

Convention = Literal["matlab", "scipy"]

# Published recipe (Script_IDIM_LS.m): closed-loop bandwidth 20 Hz, Butterworth at 5x that,
# decimation low-pass at 2x that; MATLAB keeps samples n_border = 50 .. end (1-based).
RECIPE_BUTTERWORTH_ORDER = 4
RECIPE_BUTTERWORTH_CUTOFF_HZ = 100.0
RECIPE_EDGES = (49, 0)
# DATA_EMPS time stamps were stored rounded: steps jitter by 4e-8 s, i.e. 4e-5 of 1 ms.
_EMPS_SAMPLING_RTOL = 1e-4


def load_emps(name: str = "DATA_EMPS") -> Recording:
    """Load a bundled EMPS record.

    Parameters
    ----------
    name : {"DATA_EMPS", "DATA_EMPS_PULSES"}, default ``"DATA_EMPS"``
        Bundled file (``.mat`` optional). ``DATA_EMPS`` is the estimation record,
        ``DATA_EMPS_PULSES`` the validation record.

    Returns
    -------
    Recording
        Channels ``qm`` (motor position, m), ``qg`` (reference position, m), ``vir`` (drive
        voltage, V), ``force`` $= g_\\tau v_{ir}$ (N) and, in the PULSES record,
        ``pulses`` (the 0/5 pulse train). Constants ``gtau`` (N/V), ``kp``, ``kv``.

    Notes
    -----
    The pulses are already contained in ``vir`` (it jumps by about 5 at each rising edge);
    they are returned for reference only and must **not** be added to ``vir`` or ``force``
    again. Time stamps are checked for regular sampling with a relative tolerance of 1e-4,
    because the file stores them with a step jitter of 4e-5 of the 1 ms period.
    """
    if not isinstance(name, str):
        raise SettingError(f"name must be a string, got {name!r}")
    file_name = name if name.endswith(".mat") else f"{name}.mat"
    if file_name not in ("DATA_EMPS.mat", "DATA_EMPS_PULSES.mat"):
        raise SettingError(f"name must be 'DATA_EMPS' or 'DATA_EMPS_PULSES', got {name!r}")
    raw = load_recording(data_path(file_name), time="t", sampling_rtol=_EMPS_SAMPLING_RTOL)
    if "gtau" not in raw.constants:
        raise DataError(f"{raw.source}: drive gain 'gtau' is missing")
    channels = {
        "qm": raw.channel("qm"),
        "qg": raw.channel("qg"),
        "vir": raw.channel("vir"),
        "force": raw.constants["gtau"] * raw.channel("vir"),
    }
    if "pulses_N" in raw.channels:
        channels["pulses"] = raw.channel("pulses_N")
    return Recording(time=raw.time, channels=channels, source=raw.source, constants=raw.constants)


