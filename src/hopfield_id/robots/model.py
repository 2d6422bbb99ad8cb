r"""Robots from URDF as affine regression models, $\tau = Y(q, \dot q, \ddot q)\,\theta$.

A serial or tree-structured robot with $N$ one-degree-of-freedom joints obeys the
inverse dynamics

$$
\tau = M(q)\ddot q + C(q, \dot q)\dot q + g(q) + \tau_f(\dot q)
     = Y_\mathrm{rb}(q, \dot q, \ddot q)\,\pi + Y_f(\dot q)\,\varphi ,
$$

linear in the rigid-body parameters $\pi$ (10 per link) and the friction parameters
$\varphi$. [`RobotModel`][hopfield_id.robots.RobotModel] builds this regression from a URDF with
Pinocchio
(``computeJointTorqueRegressor``), reduces it to base parameters (Gautier 1990), bounds
them in a box, and offers the same regression-model interface as
[`hopfield_id.model.GrayBoxModel`][] (``parameters``, ``box``, ``signals``,
``linear_regression().samples(Z)``), so every regression estimator of the package runs on it.

Parameter layout (the *full* vector $\theta$, names in
`RobotModel.full_parameter_names`):

* per link $i = 1..N$, Pinocchio's order of ``Inertia.toDynamicParameters()``:
  ``m{i}, mx{i}, my{i}, mz{i}, Ixx{i}, Ixy{i}, Iyy{i}, Ixz{i}, Iyz{i}, Izz{i}`` — mass, first
  moments $m c$, and the inertia about the joint frame's origin
  $I_O = I_C + m S(c)^\top S(c)$ (so the regression is linear in them);
* friction per kind, then per joint: ``fv{j}`` (viscous), ``fc{j}`` (Coulomb), ``off{j}``
  (offset), $\tau_{f,j} = F_{v,j}\dot q_j + F_{c,j}\,\mathrm{sign}(\dot q_j) + o_j$;
* optionally ``m_p, mx_p, ..., Izz_p``: a payload, a rigid body fixed to the last link and
  expressed in the last joint's frame. Inertial parameters of bodies on the same link add,
  so its regressor columns are the last link's columns.
"""

from __future__ import annotations

import difflib
import hashlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg

from ..errors import DataError, ModelError, SettingError
from ..model import Parameter, RegressionSamples
from ..model.parameters import ParameterReadouts
from ._pinocchio import require_pinocchio
from .urdf_checks import MAX_URDF_JOINTS, check_urdf

#: Most numbers of the identification matrix (``identification_states`` x joints x
#: parameters, 8 bytes each: 160 MB).
MAX_IDENTIFICATION_ENTRIES = 20_000_000

pin = require_pinocchio()

__all__ = [
    "FRICTION_KINDS",
    "INERTIAL_NAMES",
    "JointLimits",
    "PayloadBounds",
    "RobotLinearRegression",
    "RobotModel",
]

#: Friction kinds in the order their columns are appended.
FRICTION_KINDS: tuple[str, ...] = ("viscous", "coulomb", "offset")
#: Largest relative box margin a RobotModel accepts.
MAX_MARGIN = 1e6
_FRICTION_PREFIX = {"viscous": "fv", "coulomb": "fc", "offset": "off"}
#: Pinocchio's order of the 10 inertial parameters of a body (``toDynamicParameters``).
INERTIAL_NAMES: tuple[str, ...] = (
    "m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz",
)
_INERTIAL_UNITS = ("kg", "kg m", "kg m", "kg m", *(["kg m^2"] * 6))
_DIAGONAL = (4, 6, 9)  # Ixx, Iyy, Izz in INERTIAL_NAMES
_FIRST_MOMENTS = (1, 2, 3)

# Base-parameter coefficients below this (relative to max(1, max |beta|)) are rounding
# noise of the QR (its level is about eps * cond(R11) ~ 1e-14 for the robots tried), not
# kinematic constants; they are set to zero so that names and descriptions are clean.
_BETA_CLEAN = 1e-12
# A column whose distance to the span of the columns before it is below this fraction of
# its own norm is dependent. Measured: dependent columns sit at 1e-16, independent ones at
# 0.4 and above for the Panda and the UR5, so the decision is far from this threshold.
_INDEPENDENT = 1e-8
# The reduction is checked on its own stacked regressor: relative residual above this
# means the rank decision was wrong (too few or degenerate states).
_REDUCTION_CHECK = 1e-9


@dataclass(frozen=True)
class JointLimits:
    """Joint limits, one entry per kept joint; ``-inf``/``inf`` where the URDF gives none.

    A URDF ``<limit>`` with ``lower >= upper`` (e.g. ``0 0``) means "no position limit" here,
    and ``velocity <= 0`` or ``effort <= 0`` means "not given"; both are common in
    hand-written URDFs.

    Attributes
    ----------
    lower, upper : ndarray (N,)
        Position limits (rad or m).
    velocity : ndarray (N,)
        Speed limits $|\\dot q_j| \\le v_j$ (rad/s or m/s).
    effort : ndarray (N,)
        Torque or force limits $|\\tau_j| \\le \\tau_{\\max,j}$ (N m or N).
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    def __post_init__(self) -> None:
        arrays = {}
        for field in ("lower", "upper", "velocity", "effort"):
            a = np.array(getattr(self, field), dtype=float, copy=True).reshape(-1)
            if np.any(np.isnan(a)):
                raise SettingError(f"JointLimits.{field} must not contain NaN, got {a}")
            a.flags.writeable = False
            arrays[field] = a
        n = arrays["lower"].size
        for field, a in arrays.items():
            if a.size != n:
                raise SettingError(
                    f"JointLimits fields must have one entry per joint; lower has {n}, "
                    f"{field} has {a.size}"
                )
            object.__setattr__(self, field, a)
        bad = np.flatnonzero(~(self.lower < self.upper))
        if bad.size:
            j = int(bad[0])
            raise SettingError(
                f"JointLimits: lower[{j}] = {self.lower[j]} must be < upper[{j}] = "
                f"{self.upper[j]} (use -inf/inf for no limit)"
            )
        for field in ("velocity", "effort"):
            if np.any(getattr(self, field) <= 0):
                raise SettingError(f"JointLimits.{field} must be > 0 (inf for no limit)")

    def replace(self, **changes: Any) -> JointLimits:
        """A copy with some fields replaced (scalars broadcast to every joint)."""
        n = self.lower.size
        return replace(self, **{k: np.broadcast_to(v, (n,)) for k, v in changes.items()})


@dataclass(frozen=True)
class PayloadBounds:
    r"""What is known about a payload the last link may carry: its mass and its extent.

    The payload is any rigid body of mass $0 \le m \le$ ``mass`` whose material lies
    within ``radius`` of the origin of the last joint's frame. Then, for every payload,

    $$
    |m c_k| \le M r, \qquad 0 \le I_{kk} \le M r^2, \qquad |I_{kl}| \le M r^2/2 ,
    $$

    because $I_{xx} = \int (y^2 + z^2)\,dm \le \int |p|^2 dm \le m r^2$ and
    $|I_{xy}| = |\int xy\,dm| \le \int (x^2 + y^2)/2\,dm$. These are the payload's box.

    Attributes
    ----------
    mass : float
        Largest payload mass $M > 0$ (kg).
    radius : float
        Radius $r > 0$ (m) of the ball about the last joint frame's origin that
        contains the payload.
    """

    mass: float
    radius: float

    def __post_init__(self) -> None:
        for field in ("mass", "radius"):
            v = getattr(self, field)
            if not isinstance(v, (int, float)) or not 0 < float(v) < math.inf:
                raise SettingError(f"PayloadBounds.{field} must be a finite number > 0, got {v!r}")
            object.__setattr__(self, field, float(v))

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of the 10 payload parameters (Pinocchio's order)."""
        M, r = self.mass, self.radius
        lower = np.array([0.0, -M * r, -M * r, -M * r, 0.0, -M * r**2 / 2, 0.0,
                          -M * r**2 / 2, -M * r**2 / 2, 0.0])
        upper = np.array([M, M * r, M * r, M * r, M * r**2, M * r**2 / 2, M * r**2,
                          M * r**2 / 2, M * r**2 / 2, M * r**2])
        return lower, upper


def _is_prismatic(shortname: str) -> bool:
    return shortname in ("JointModelPX", "JointModelPY", "JointModelPZ",
                         "JointModelPrismaticUnaligned")


def _check_number(value: Any, name: str, *, positive: bool = True) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SettingError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or (positive and not v > 0):
        raise SettingError(f"{name} must be a finite number{' > 0' if positive else ''}, "
                           f"got {value!r}")
    return v


class RobotModel(ParameterReadouts):
    r"""A robot's inverse dynamics as an affine regression in its base parameters.

    Build it with [`from_urdf`][hopfield_id.robots.RobotModel.from_urdf] (or from a Pinocchio
    model). The estimated vector is
    the base-parameter vector $\theta_b = K\theta$ (`base_map`), of size
    `rank`, with $Y(q, \dot q, \ddot q)\,\theta = Y_b(q, \dot q, \ddot q)\,\theta_b$
    for every state, where $Y_b$ is a subset of the columns of $Y$.

    **Base parameters** (Gautier 1990). The full regressor is evaluated at ``S`` random
    states and stacked, $W = [Y(x_1); \dots; Y(x_S)]$. Its numerical rank comes from
    QR with column pivoting, $W P = Q R$:
    $r = \#\{i : |R_{ii}| > \epsilon\,|R_{11}|\}$ with
    $\epsilon = \max(SN, n)\cdot 2.2\cdot10^{-16}$ (the tolerance of
    `numpy.linalg.matrix_rank`); `rank_gap` reports how clean the decision was
    (about $10^{13}$ for the Panda). The kept columns are then the first independent
    ones in the full-vector order, from a QR without pivoting: column $j$ is kept when
    its distance to the span of the columns before it exceeds $10^{-8}$ of its norm
    (measured: dependent columns at $10^{-16}$, independent ones above 0.4); the count
    must equal $r$. Unlike the pivot order, which follows column norms and so the random
    states, this choice is structural, and it regroups later links' parameters onto earlier
    links' as the symbolic rules do. With $W_1$ the kept and $W_2$ the dropped
    columns, $\beta$ solves $W_2 = W_1\beta$ (least squares, exact to rounding),
    so $\theta_b = \theta_1 + \beta\theta_2$ and $K = [I\ \beta]$ up to the
    column order. The decomposition is done on the rigid-body and friction columns; the
    payload's columns equal the last link's, so $K$ repeats the last link's columns.
    States are drawn uniformly: $q$ within the position limits ($\pm\pi$ where
    none), $\dot q$ within $\pm v$ ($v$ the speed limit, 1 where none),
    $\ddot q$ within $\pm 2v$ per second.

    **Boxes.** Each full parameter gets $\theta_n \pm h$ with
    $h = \max(\rho|\theta_n|, a)$, $\rho$ the relative ``margin`` and $a$
    an absolute floor, then physical signs are imposed: masses, the diagonal inertia entries
    about the joint frame, viscous and Coulomb friction have lower bound
    $\max(0, \theta_n - h)$. The floors make zero or tiny nominal values (products of
    inertia, friction the URDF leaves at 0) uncertain at the link's own scale:

    * link $i$ of mass $m_i > 0$ with radius of gyration about its joint frame
      $\varrho_i = \sqrt{\mathrm{tr} I_{O,i} / (2 m_i)}$: first moments
      $a = \rho\, m_i \varrho_i$ (the largest $|m c|$ a body of that mass and
      $\int |p|^2 dm$ can have), inertia entries $a = \rho\, m_i\varrho_i^2 =
      \rho\,\mathrm{tr} I_{O,i}/2$ (at least the largest diagonal entry's margin);
      a massless link uses the mean mass and mean $\varrho$ of the massive links;
    * friction of joint $j$: $a = \rho\,\bar\tau_j$ for Coulomb and offset and
      $a = \rho\,\bar\tau_j/\bar v_j$ for viscous, $\bar\tau_j$ the RMS of the
      joint's rigid-body torque (URDF parameters) and $\bar v_j$ the RMS speed over the
      random states: friction may be up to $\rho$ times a typical torque;
    * the payload: [`PayloadBounds`][hopfield_id.robots.PayloadBounds], with nominal 0 (no payload
      at the start);
    * ``friction_bounds``, where given, replace the friction boxes.

    The base box is the interval image of the full box through $K$:
    $c_b = K c$, $h_b = |K|\,h$ (elementwise absolute value). Each base
    coordinate's interval is exact (the range of $\theta_{b,i}$ over the full box), and
    the product of the intervals is a sound outer box of the set
    $\{K\theta : \ell \le \theta \le u\}$. The base nominal is $K\theta_n$, moved
    to the interval's centre (and said so in the parameter's description) in the rare case
    that it lies on a bound, since estimators must start strictly inside.

    Parameters
    ----------
    pinocchio_model : pinocchio.Model
        A fixed-base model whose joints all have one degree of freedom (revolute, prismatic,
        helical, or unbounded revolute); lock the others first.
    margin : float
        Relative margin $\rho > 0$ of the boxes (e.g. 0.5 for $\pm 50\%$).
    friction : sequence of str
        Friction kinds modelled per joint, a subset of ``("viscous", "coulomb", "offset")``.
        Nominal values: the URDF's ``damping`` (viscous) and ``friction`` (Coulomb), offset 0.
    payload : PayloadBounds or None
        Append the 10 payload parameters bounded as described, or None for no payload slot.
    friction_bounds : mapping of str to (lower, upper), optional
        Explicit boxes for friction kinds, e.g. ``{"coulomb": (0.0, 2.0)}``; bounds are
        scalars or one value per joint. URDF friction is often a placeholder (the Panda's
        ``damping=0.003``, ``friction=0``), so real hardware needs these. The nominal value
        stays the URDF's if it lies strictly inside, else it is the interval's midpoint.
    identification_states : int, optional
        Number ``S`` of random states stacked for the rank decision; default
        $\max(100, \lceil 4n/N\rceil)$ (at least four rows per parameter).
    seed : int
        Seed of those states. The base parameters are structural: any seed gives the same
        rank and map (to rounding); it only fixes the reported condition number.
    name : str, optional
        Model name (default: the Pinocchio model's, i.e. the URDF robot name).

    Raises
    ------
    ModelError
        For unsupported joints, a non-zero armature, or a failed reduction.
    SettingError
        For bad settings (margin, friction kinds, ...).

    Examples
    --------
    The Panda's arm with its fingers locked: 70 inertial and 21 friction parameters reduce to
    64 base parameters; the base regressor reproduces the full one.

    >>> import numpy as np
    >>> from hopfield_id.robots import RobotModel, example_robot_urdf
    >>> model = RobotModel.from_urdf(example_robot_urdf("panda"), margin=0.5,
    ...                              joints=[f"panda_joint{i}" for i in range(1, 8)])
    >>> model.n_full, model.rank, model.parameter_names[:3]
    (91, 64, ('Izz1R', 'mx2', 'my2R'))
    >>> q, qd, qdd = np.full(7, -0.5), np.full(7, 0.3), np.ones(7)
    >>> theta = model.theta_full_nominal
    >>> tau = model.full_regressor(q, qd, qdd) @ theta
    >>> bool(np.allclose(model.regressor(q, qd, qdd) @ model.to_base(theta), tau))
    True
    """

    is_affine = True

    def __init__(
        self,
        pinocchio_model: Any,
        *,
        margin: float,
        friction: Sequence[str] = FRICTION_KINDS,
        payload: PayloadBounds | None = None,
        friction_bounds: Mapping[str, tuple[Any, Any]] | None = None,
        identification_states: int | None = None,
        seed: int = 0,
        name: str | None = None,
    ) -> None:
        if not isinstance(pinocchio_model, pin.Model):
            raise ModelError(
                f"pinocchio_model must be a pinocchio.Model, got {type(pinocchio_model).__name__}; "
                "use RobotModel.from_urdf(path, ...) for a URDF file"
            )
        self.margin = _check_number(margin, "margin")
        if self.margin > MAX_MARGIN:
            # Box half widths are margin·|θ_n|: beyond this they overflow the regrouped
            # base boxes' arithmetic long before they mean anything physically.
            raise SettingError(f"margin must be at most {MAX_MARGIN:g} (a relative box "
                               f"margin), got {margin!r}")
        self.friction = _friction_kinds(friction)
        if payload is not None and not isinstance(payload, PayloadBounds):
            raise SettingError(
                f"payload must be PayloadBounds(mass=..., radius=...) or None, got {payload!r}"
            )
        self.payload = payload
        self.name = str(name if name is not None else pinocchio_model.name)
        self._pm = pinocchio_model
        if pinocchio_model.njoints - 1 > MAX_URDF_JOINTS:
            raise ModelError(
                f"the robot has {pinocchio_model.njoints - 1} movable joints, more than the "
                f"{MAX_URDF_JOINTS} supported; lock some with from_urdf(..., joints=[...])")
        self._pd = pinocchio_model.createData()
        self._describe_joints()
        self.friction_bounds = self._check_friction_bounds(friction_bounds)
        self._layout()
        if identification_states is None:
            identification_states = max(100, math.ceil(4 * self.n_full / self.n_joints))
        if (isinstance(identification_states, bool) or int(identification_states)
                != identification_states or identification_states < 1):
            raise SettingError(
                f"identification_states must be a positive integer, got {identification_states!r}"
            )
        # The identification matrix holds states x joints x parameters numbers.
        entries = int(identification_states) * self.n_joints * self.n_full
        if entries > MAX_IDENTIFICATION_ENTRIES:
            raise SettingError(
                f"identification_states = {identification_states} makes a "
                f"{int(identification_states) * self.n_joints} x {self.n_full} "
                f"identification matrix ({entries:.3g} numbers), more than the "
                f"{MAX_IDENTIFICATION_ENTRIES:.0e} supported; use at most "
                f"{MAX_IDENTIFICATION_ENTRIES // (self.n_joints * self.n_full)} states")
        self.identification_states = int(identification_states)
        self.seed = int(seed)
        self._reduce()
        self._boxes()

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        *,
        margin: float,
        joints: Sequence[str] | None = None,
        locked_configuration: Mapping[str, float] | None = None,
        friction: Sequence[str] = FRICTION_KINDS,
        payload: PayloadBounds | None = None,
        friction_bounds: Mapping[str, tuple[Any, Any]] | None = None,
        identification_states: int | None = None,
        seed: int = 0,
        name: str | None = None,
        without: Sequence[str] = (),
    ) -> RobotModel:
        """Load a fixed-base robot from a URDF file.

        Parameters
        ----------
        path : str or Path
            The URDF file ([`hopfield_id.robots.example_robot_urdf`][] finds the ones of
            example-robot-data).
        margin : float
            Relative box margin, see [`RobotModel`][hopfield_id.robots.RobotModel].
        joints : sequence of str, optional
            Names of the joints to keep (default: every movable joint). The others are
            locked at ``locked_configuration`` with ``pinocchio.buildReducedModel``, which
            merges their bodies into the kept parent link. Kept joints stay in the URDF's
            tree order, whatever the order given here.
        locked_configuration : mapping of str to float, optional
            Position of locked one-dimensional joints (default: Pinocchio's neutral
            configuration, 0); must lie within the joint's limits.
        friction, payload, friction_bounds, identification_states, seed, name
            As for [`RobotModel`][hopfield_id.robots.RobotModel].
        without : sequence of str, optional
            Links to remove with everything attached below them, before the model is
            built: e.g. ``("panda_hand",)`` for a Panda arm that carries no hand (the
            URDF's hand would otherwise be merged into link 7 with its mass).

        Raises
        ------
        ModelError
            Missing or unparsable file, unknown joint names (with a suggestion), a locked
            position outside its limits, unsupported joints.
        """
        path = Path(path)
        if not path.is_file():
            raise ModelError(f"URDF file {str(path)!r} does not exist")
        # Loops, NaN values, mimic joints and sizes are refused before the native parser
        # sees them (it crashes, zeroes or ignores them).
        summary = check_urdf(path)
        # Checked outside the parser's try: its errors name `without`, not the file.
        text, removed = _urdf_without(path, without) if without else (None, ())
        try:
            if text is not None:
                full = pin.buildModelFromXML(text)
            else:
                full = pin.buildModelFromUrdf(str(path))
        except (RuntimeError, ValueError) as exc:
            raise ModelError(f"could not read URDF {str(path)!r}: {exc}") from exc
        movable = [full.names[i] for i in range(1, full.njoints)]
        if joints is None:
            keep = set(movable)
        else:
            if isinstance(joints, str):
                raise SettingError(f"joints must be a sequence of joint names, got {joints!r}")
            keep = set()
            for j in joints:
                if j in removed:
                    raise ModelError(f"joints: {j!r} lies below a link removed by without="
                                     f"{tuple(without)!r}; keep it or remove it from joints")
                if j not in movable:
                    close = difflib.get_close_matches(str(j), movable, n=1)
                    hint = f"; did you mean {close[0]!r}?" if close else ""
                    raise ModelError(
                        f"joints: {j!r} is not a movable joint of {path.name}{hint} "
                        f"Movable joints: {', '.join(movable)}"
                    )
                if j in keep:
                    raise ModelError(f"joints: {j!r} is listed twice")
                keep.add(j)
            if not keep:
                raise ModelError("joints must name at least one joint to keep")
        mimic = [j for j in summary.mimic if j in keep]
        if mimic:
            raise ModelError(
                f"joint {mimic[0]!r} of {path.name} is a mimic joint, which is not supported "
                "(its motion is another joint's); lock it with from_urdf(..., joints=[...] "
                "without it)"
            )
        q_ref = pin.neutral(full)
        locked_configuration = dict(locked_configuration or {})
        for jname, value in locked_configuration.items():
            if jname not in movable:
                raise ModelError(f"locked_configuration: {jname!r} is not a joint of {path.name}")
            if jname in keep:
                raise ModelError(
                    f"locked_configuration: {jname!r} is kept, not locked; remove it from "
                    "locked_configuration or from joints"
                )
            jid = full.getJointId(jname)
            if full.joints[jid].nq != 1:
                raise ModelError(
                    f"locked_configuration: {jname!r} has {full.joints[jid].nq} configuration "
                    "coordinates; only one-dimensional joints can be given a position here"
                )
            q_ref[full.joints[jid].idx_q] = _check_number(
                value, f"locked_configuration[{jname!r}]", positive=False)
        lock = [full.getJointId(n) for n in movable if n not in keep]
        for jid in lock:
            j = full.joints[jid]
            for k in range(j.idx_q, j.idx_q + j.nq):
                lo, hi = full.lowerPositionLimit[k], full.upperPositionLimit[k]
                if lo < hi and not lo <= q_ref[k] <= hi:
                    raise ModelError(
                        f"locked joint {full.names[jid]!r} sits at {q_ref[k]}, outside its "
                        f"limits [{lo}, {hi}]; give locked_configuration={{"
                        f"{full.names[jid]!r}: value}}"
                    )
        reduced = pin.buildReducedModel(full, lock, q_ref) if lock else full
        reduced.name = full.name
        return cls(reduced, margin=margin, friction=friction, payload=payload,
                   friction_bounds=friction_bounds,
                   identification_states=identification_states, seed=seed, name=name)

    def _describe_joints(self) -> None:
        m = self._pm
        if m.nv == 0:
            raise ModelError("the robot has no movable joint")
        if np.any(np.asarray(m.armature) != 0):
            raise ModelError(
                "the Pinocchio model has a non-zero armature, which pinocchio.rnea adds but "
                "the joint-torque regressor does not; set model.armature to 0"
            )
        names, prismatic, idx_q, nqs = [], [], [], []
        for i in range(1, m.njoints):
            j = m.joints[i]
            short = j.shortname()
            if j.nv != 1 or j.nq not in (1, 2) or "Mimic" in short:
                raise ModelError(
                    f"joint {m.names[i]!r} ({short}, nq={j.nq}, nv={j.nv}) is not supported: "
                    "only one-degree-of-freedom joints can be kept; lock it with "
                    "from_urdf(..., joints=[...])"
                )
            names.append(m.names[i])
            prismatic.append(_is_prismatic(short))
            idx_q.append(j.idx_q)
            nqs.append(j.nq)
        self.joint_names: tuple[str, ...] = tuple(names)
        self.n_joints = len(names)
        self.prismatic = np.array(prismatic)
        self._idx_q = np.array(idx_q)
        self._unbounded = np.array([n == 2 for n in nqs])
        self._plain = not self._unbounded.any()
        lo = np.full(self.n_joints, -np.inf)
        hi = np.full(self.n_joints, np.inf)
        for k in range(self.n_joints):
            if not self._unbounded[k]:
                a, b = m.lowerPositionLimit[idx_q[k]], m.upperPositionLimit[idx_q[k]]
                if a < b:
                    lo[k], hi[k] = a, b
        vel = np.where(np.asarray(m.velocityLimit) > 0, m.velocityLimit, np.inf)
        eff = np.where(np.asarray(m.effortLimit) > 0, m.effortLimit, np.inf)
        self.limits = JointLimits(lower=lo, upper=hi, velocity=vel, effort=eff)

    def _layout(self) -> None:
        N = self.n_joints
        names: list[str] = []
        units: list[str] = []
        for i in range(1, N + 1):
            names += [f"{p}{i}" for p in INERTIAL_NAMES]
            units += list(_INERTIAL_UNITS)
        self._n_rigid = 10 * N
        for kind in self.friction:
            for j in range(N):
                names.append(f"{_FRICTION_PREFIX[kind]}{j + 1}")
                if kind == "viscous":
                    units.append("N s/m" if self.prismatic[j] else "N m s/rad")
                else:
                    units.append("N" if self.prismatic[j] else "N m")
        self._n_robot = len(names)  # rigid + friction: the columns the QR sees
        if self.payload is not None:
            names += [f"{p}_p" for p in INERTIAL_NAMES]
            units += list(_INERTIAL_UNITS)
        self.full_parameter_names: tuple[str, ...] = tuple(names)
        self.full_parameter_units: tuple[str, ...] = tuple(units)
        self.n_full = len(names)
        # Friction entries of the regressor: row j, column c, value from [qd, sign(qd), 1].
        rows, cols, src = [], [], []
        for b, kind in enumerate(self.friction):
            for j in range(N):
                rows.append(j)
                cols.append(self._n_rigid + b * N + j)
                src.append(FRICTION_KINDS.index(kind) * N + j)
        self._f_rows = np.array(rows, dtype=int)
        self._f_cols = np.array(cols, dtype=int)
        self._f_src = np.array(src, dtype=int)
        self._ones = np.ones(N)

    def friction_columns(self, kind: str) -> np.ndarray:
        """Full-vector indices of one friction kind's columns, one per joint (empty if the
        model does not carry that kind)."""
        if kind not in FRICTION_KINDS:
            raise SettingError(f"kind must be one of {', '.join(FRICTION_KINDS)}, got {kind!r}")
        if kind not in self.friction:
            return np.zeros(0, dtype=int)
        b = self.friction.index(kind)
        return self._n_rigid + b * self.n_joints + np.arange(self.n_joints)

    # -- regressors ---------------------------------------------------------------------
    def pin_configuration(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio configuration of joint positions ``q`` (N,): unbounded revolute joints
        become $(\\cos q_j, \\sin q_j)$."""
        if self._plain:
            return q
        out = np.empty(self._pm.nq)
        for k in range(self.n_joints):
            i = self._idx_q[k]
            if self._unbounded[k]:
                out[i], out[i + 1] = math.cos(q[k]), math.sin(q[k])
            else:
                out[i] = q[k]
        return out

    def _robot_regressor(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        # (N, rigid + friction) columns, the payload excluded.
        Y = np.zeros((self.n_joints, self._n_robot))
        Y[:, : self._n_rigid] = pin.computeJointTorqueRegressor(
            self._pm, self._pd, self.pin_configuration(q), qd, qdd)
        Y[self._f_rows, self._f_cols] = np.concatenate((qd, np.sign(qd), self._ones))[self._f_src]
        return Y

    def _check_state(self, q: Any, qd: Any, qdd: Any) -> tuple[np.ndarray, ...]:
        out = []
        for label, v in (("q", q), ("qd", qd), ("qdd", qdd)):
            a = np.asarray(v, dtype=float)
            if a.shape != (self.n_joints,):
                raise DataError(
                    f"{label} must have shape ({self.n_joints},) for joints "
                    f"{', '.join(self.joint_names)}; got {a.shape}"
                )
            out.append(a)
        return tuple(out)

    def full_regressor(self, q: Any, qd: Any, qdd: Any) -> np.ndarray:
        r"""Full regressor $Y(q, \dot q, \ddot q)$, shape (N, `n_full`).

        $Y\theta$ with the URDF's parameters equals ``pinocchio.rnea`` plus friction.
        """
        q, qd, qdd = self._check_state(q, qd, qdd)
        Y = self._robot_regressor(q, qd, qdd)
        if self.payload is None:
            return Y
        last = slice(self._n_rigid - 10, self._n_rigid)
        return np.concatenate((Y, Y[:, last]), axis=1)

    def regressor(self, q: Any, qd: Any, qdd: Any) -> np.ndarray:
        r"""Base regressor $Y_b(q, \dot q, \ddot q)$, shape (N, `n_parameters`).

        The per-sample path: one Pinocchio call, a column selection and the friction
        entries (about 10 µs for a 7-joint arm). $\tau = Y_b\theta_b$.
        """
        # Float64 1-D inputs skip the conversion: this runs once per sample in loops.
        if not (type(q) is np.ndarray and type(qd) is np.ndarray and type(qdd) is np.ndarray
                and q.dtype == qd.dtype == qdd.dtype == np.float64
                and q.shape == qd.shape == qdd.shape == (self.n_joints,)):
            q, qd, qdd = self._check_state(q, qd, qdd)
        Yr = pin.computeJointTorqueRegressor(self._pm, self._pd, self.pin_configuration(q),
                                             qd, qdd)
        out = np.zeros((self.n_joints, self.n_parameters))
        out[:, : self._n_rigid_base] = Yr[:, self._rigid_base]
        out[self._bf_rows, self._bf_cols] = np.concatenate(
            (qd, np.sign(qd), self._ones))[self._bf_src]
        return out

    def regressors(self, q: Any, qd: Any, qdd: Any, *, full: bool = False) -> np.ndarray:
        """Base (or full) regressors of a record, shape (S, N, n).

        Parameters
        ----------
        q, qd, qdd : array_like, shape (S, N)
        full : bool
            Full instead of base regressors.
        """
        Q, QD, QDD = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (q, qd, qdd))
        if not Q.shape == QD.shape == QDD.shape or Q.shape[1:] != (self.n_joints,):
            raise DataError(
                f"q, qd, qdd must all have shape (S, {self.n_joints}); got {Q.shape}, "
                f"{QD.shape}, {QDD.shape}"
            )
        if not (np.all(np.isfinite(Q)) and np.all(np.isfinite(QD)) and np.all(np.isfinite(QDD))):
            raise DataError("q, qd and qdd must be finite")
        if not full:
            # The per-sample path of regressor(): a third of the time of the full regressor
            # plus a column selection, and the same numbers (the same Pinocchio call and
            # friction entries).
            out = np.empty((Q.shape[0], self.n_joints, self.n_parameters))
            for k in range(Q.shape[0]):
                out[k] = self.regressor(Q[k], QD[k], QDD[k])
            return out
        Y = np.empty((Q.shape[0], self.n_joints, self._n_robot))
        for k in range(Q.shape[0]):
            Y[k] = self._robot_regressor(Q[k], QD[k], QDD[k])
        if self.payload is None:
            return Y
        return np.concatenate((Y, Y[:, :, self._n_rigid - 10 : self._n_rigid]), axis=2)

    # -- base parameters -------------------------------------------------------------------
    def random_states(self, count: int, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
        """States drawn as for the rank decision (see the class docstring); (count, N) each."""
        N = self.n_joints
        lo = np.where(np.isfinite(self.limits.lower), self.limits.lower, -np.pi)
        hi = np.where(np.isfinite(self.limits.upper), self.limits.upper, np.pi)
        v = np.where(np.isfinite(self.limits.velocity), self.limits.velocity, 1.0)
        q = rng.uniform(lo, hi, size=(count, N))
        qd = rng.uniform(-v, v, size=(count, N))
        qdd = rng.uniform(-2 * v, 2 * v, size=(count, N))
        return q, qd, qdd

    def _reduce(self) -> None:
        rng = np.random.default_rng(self.seed)
        S = self.identification_states
        q, qd, qdd = self.random_states(S, rng)
        W = np.concatenate([self._robot_regressor(q[k], qd[k], qdd[k]) for k in range(S)])
        # 1. The rank: QR with column pivoting, |R_ii| against eps * max(shape) * |R_11|.
        _, R, _ = scipy.linalg.qr(W, mode="economic", pivoting=True)
        d = np.abs(np.diag(R))
        self.rank_tolerance = max(W.shape) * np.finfo(float).eps
        r = int(np.sum(d > self.rank_tolerance * d[0]))
        if r == 0:
            raise ModelError("the regressor is zero at every sampled state: nothing to identify")
        self.rank = r
        #: |R_rr| / |R_(r+1)(r+1)| of the pivoted QR: how far kept and dropped columns are apart.
        self.rank_gap = float(d[r - 1] / d[r]) if r < d.size and d[r] > 0 else math.inf
        # 2. Which columns: the first independent ones in the full-vector order, from a QR
        # *without* pivoting (|R_jj| is column j's distance to the span of the columns before
        # it). Pivoting picks by column norm, which depends on the random states; this order
        # is structural, and regroups later links' parameters onto earlier links' (as the
        # symbolic rules of Khalil and Gautier do).
        R0 = scipy.linalg.qr(W, mode="r")[0]
        norms = np.linalg.norm(W, axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            distance = np.where(norms > self.rank_tolerance * norms.max(),
                                np.abs(np.diag(R0)) / norms, 0.0)
        base = np.flatnonzero(distance > _INDEPENDENT)
        if base.size != r:
            raise ModelError(
                f"the ordered column selection found {base.size} independent columns where "
                f"the pivoted QR found rank {r}; increase identification_states"
            )
        dep = np.setdiff1d(np.arange(self._n_robot), base)
        beta = scipy.linalg.lstsq(W[:, base], W[:, dep])[0] if dep.size else np.zeros((r, 0))
        beta[np.abs(beta) < _BETA_CLEAN * max(1.0, np.abs(beta).max(initial=0.0))] = 0
        K = np.zeros((r, self.n_full))
        K[np.arange(r), base] = 1.0
        K[:, dep] = beta
        if self.payload is not None:
            K[:, self._n_robot:] = K[:, self._n_rigid - 10 : self._n_rigid]
        residual = np.linalg.norm(W - W[:, base] @ K[:, : self._n_robot]) / np.linalg.norm(W)
        if not residual < _REDUCTION_CHECK:
            raise ModelError(
                f"the base-parameter reduction does not reproduce the regressor (relative "
                f"residual {residual:.2e}); increase identification_states"
            )
        K.flags.writeable = False
        self.base_map = K
        self.base_columns = base
        self.condition_number = float(np.linalg.cond(W[:, base]))
        # Fast-path bookkeeping of regressor(): rigid base columns come first (the full order
        # puts links before friction), then the friction entries of the base columns.
        rigid = base[base < self._n_rigid]
        self._rigid_base = rigid
        self._n_rigid_base = rigid.size
        f_of_col = {int(c): k for k, c in enumerate(self._f_cols)}
        rows, cols, src = [], [], []
        for pos, c in enumerate(base):
            if c >= self._n_rigid:
                k = f_of_col[int(c)]
                rows.append(self._f_rows[k])
                cols.append(pos)
                src.append(self._f_src[k])
        self._bf_rows, self._bf_cols, self._bf_src = (np.array(rows, int), np.array(cols, int),
                                                      np.array(src, int))
        # Scales used by the friction floors of the boxes.
        pi = self.link_parameters_nominal.ravel()
        tau = (W[:, : self._n_rigid] @ pi).reshape(S, self.n_joints)
        self._torque_rms = np.sqrt(np.mean(tau**2, axis=0))
        self._speed_rms = np.sqrt(np.mean(qd**2, axis=0))

    # -- nominal values and boxes --------------------------------------------------------------
    @cached_property
    def link_parameters_nominal(self) -> np.ndarray:
        """URDF inertial parameters, shape (N, 10), Pinocchio's order (locked bodies merged)."""
        out = np.array([self._pm.inertias[i].toDynamicParameters()
                        for i in range(1, self._pm.njoints)])
        out.flags.writeable = False
        return out

    @cached_property
    def friction_nominal(self) -> dict[str, np.ndarray]:
        """Nominal friction per kind: the URDF's ``damping`` (viscous), ``friction``
        (Coulomb) and 0 (offset), or the midpoint of ``friction_bounds`` where the URDF value
        is not strictly inside them."""
        out = {
            "viscous": np.asarray(self._pm.damping, dtype=float).copy(),
            "coulomb": np.asarray(self._pm.friction, dtype=float).copy(),
            "offset": np.zeros(self.n_joints),
        }
        for kind, (lo, hi) in self.friction_bounds.items():
            v = out[kind]
            inside = (lo < v) & (v < hi)
            out[kind] = np.where(inside, v, 0.5 * (lo + hi))
        return out

    def _check_friction_bounds(
        self, bounds: Mapping[str, tuple[Any, Any]] | None
    ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for kind, pair in (bounds or {}).items():
            if kind not in self.friction:
                raise SettingError(
                    f"friction_bounds: {kind!r} is not a friction kind of this model "
                    f"(friction={self.friction})"
                )
            try:
                lo, hi = (np.broadcast_to(np.asarray(v, dtype=float), (self.n_joints,)).copy()
                          for v in pair)
            except (TypeError, ValueError):
                raise SettingError(
                    f"friction_bounds[{kind!r}] must be (lower, upper), each a number or "
                    f"{self.n_joints} numbers, got {pair!r}"
                ) from None
            if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
                raise SettingError(
                    f"friction_bounds[{kind!r}] needs finite lower < upper, got {lo}, {hi}")
            if kind != "offset" and np.any(lo < 0):
                raise SettingError(
                    f"friction_bounds[{kind!r}]: {kind} friction is >= 0, got lower {lo}")
            out[kind] = (lo, hi)
        return out

    def full_parameters(
        self,
        *,
        links: Any = None,
        viscous: Any = None,
        coulomb: Any = None,
        offset: Any = None,
        payload: Any = None,
    ) -> np.ndarray:
        """Assemble a full parameter vector; every part defaults to its nominal value.

        Parameters
        ----------
        links : array_like (N, 10), optional
            Inertial parameters per link (default: the URDF's).
        viscous, coulomb, offset : array_like (N,) or float, optional
            Friction values (default: the URDF's); kinds the model does not carry must be
            left at None.
        payload : array_like (10,), optional
            Payload parameters in the last joint frame (e.g.
            ``pinocchio.Inertia(...).toDynamicParameters()``); default none. Without a
            payload slot they are added to the last link, which is the same body physically.

        Returns
        -------
        ndarray (n_full,)
        """
        N = self.n_joints
        lk = np.array(self.link_parameters_nominal if links is None else links, dtype=float)
        if lk.shape != (N, 10):
            raise SettingError(f"links must have shape ({N}, 10), got {lk.shape}")
        parts = [lk.ravel()]
        given = {"viscous": viscous, "coulomb": coulomb, "offset": offset}
        for kind in FRICTION_KINDS:
            v = given[kind]
            if kind not in self.friction:
                if v is not None:
                    raise SettingError(
                        f"{kind}= was given but the model has no {kind} friction "
                        f"(friction={self.friction})"
                    )
                continue
            arr = self.friction_nominal[kind] if v is None else np.broadcast_to(
                np.asarray(v, dtype=float), (N,))
            parts.append(np.asarray(arr, dtype=float))
        theta = np.concatenate(parts)
        if payload is not None:
            p = np.asarray(payload, dtype=float).reshape(-1)
            if p.shape != (10,):
                raise SettingError(f"payload must have 10 inertial parameters, got {p.shape}")
            if self.payload is None:
                theta[self._n_rigid - 10 : self._n_rigid] += p
            else:
                theta = np.concatenate((theta, p))
        elif self.payload is not None:
            theta = np.concatenate((theta, np.zeros(10)))
        return theta

    @cached_property
    def theta_full_nominal(self) -> np.ndarray:
        """Full nominal vector: URDF links and friction, no payload."""
        out = self.full_parameters()
        out.flags.writeable = False
        return out

    def _boxes(self) -> None:
        rho = self.margin
        N = self.n_joints
        links = self.link_parameters_nominal
        mass = links[:, 0]
        radius = np.zeros(N)
        massive = mass > 0
        if not massive.any():
            raise ModelError("every link of the robot is massless; nothing to bound")
        trace = links[:, 4] + links[:, 6] + links[:, 9]
        radius[massive] = np.sqrt(trace[massive] / (2 * mass[massive]))
        m_fill, r_fill = mass[massive].mean(), radius[massive].mean()
        scale_m = np.where(massive, mass, m_fill)
        scale_r = np.where(massive, radius, r_fill)
        floor = np.zeros(self.n_full)
        nonneg = np.zeros(self.n_full, dtype=bool)
        for i in range(N):
            f = np.empty(10)
            f[0] = rho * scale_m[i]
            f[1:4] = rho * scale_m[i] * scale_r[i]
            f[4:] = rho * scale_m[i] * scale_r[i] ** 2
            floor[10 * i : 10 * i + 10] = f
            nonneg[10 * i + np.array((0, *_DIAGONAL))] = True
        for b, kind in enumerate(self.friction):
            cols = slice(self._n_rigid + b * N, self._n_rigid + (b + 1) * N)
            if kind == "viscous":
                floor[cols] = rho * self._torque_rms / self._speed_rms
            else:
                floor[cols] = rho * self._torque_rms
            nonneg[cols] = kind != "offset"
        theta = self.theta_full_nominal
        h = np.maximum(rho * np.abs(theta), floor)
        lower, upper = theta - h, theta + h
        lower[nonneg] = np.maximum(lower[nonneg], 0.0)
        for kind, (lo_f, hi_f) in self.friction_bounds.items():
            cols = self.friction_columns(kind)
            lower[cols], upper[cols] = lo_f, hi_f
        if self.payload is not None:
            lower[self._n_robot:], upper[self._n_robot:] = self.payload.box()
        bad = np.flatnonzero(~(lower < upper))
        if bad.size:
            j = int(bad[0])
            raise ModelError(
                f"the box of {self.full_parameter_names[j]} is empty ([{lower[j]}, {upper[j]}]): "
                "its URDF value and its floor are both 0; pass friction_bounds={kind: (lower, "
                "upper)} for friction"
            )
        for name, arr in (("full_lower", lower), ("full_upper", upper)):
            arr.flags.writeable = False
            setattr(self, name, arr)

        K = self.base_map
        centre = K @ (0.5 * (lower + upper))
        half = np.abs(K) @ (0.5 * (upper - lower))
        b_lo, b_hi = centre - half, centre + half
        nominal = K @ theta
        params = []
        robot_cols = np.arange(self.n_full) < self._n_robot
        for i, col in enumerate(self.base_columns):
            row = K[i]
            pivot = self.full_parameter_names[col]
            regrouped = np.count_nonzero(row[robot_cols]) > 1
            pname = pivot + "R" if regrouped else pivot
            terms = []
            for j in np.flatnonzero(row):
                c = row[j]
                # Kinematic coefficients of +-1 come out of the QR within a few ulps.
                unit = abs(abs(c) - 1.0) < 1e-9
                coef = ("" if c > 0 else "-") if unit else f"{c:.6g}*"
                terms.append(f"{coef}{self.full_parameter_names[j]}")
            desc = " + ".join(terms).replace("+ -", "- ")
            nom = nominal[i]
            if not b_lo[i] < nom < b_hi[i]:
                nom = centre[i]
                desc += "; nominal moved to the box centre (the URDF value is on a bound)"
            params.append(Parameter(pname, nominal=float(nom), lower=float(b_lo[i]),
                                    upper=float(b_hi[i]), unit=self.full_parameter_units[col],
                                    description=desc))
        self.parameters: tuple[Parameter, ...] = tuple(params)

    # -- the regression-model interface --------------------------------------------------------
    # parameter_names, n_parameters, theta_nominal and box come from ParameterReadouts: the
    # parameters are the base parameters (names: the kept full parameter, suffix ``R`` if
    # regrouped; nominal K theta_n; box: the interval image of the full box).

    @cached_property
    def signals(self) -> tuple[str, ...]:
        """Columns of a measured sample: ``q1..qN, qd1..qN, qdd1..qN, tau1..tauN``."""
        N = self.n_joints
        return tuple(f"{p}{j}" for p in ("q", "qd", "qdd", "tau") for j in range(1, N + 1))

    def linear_regression(self) -> RobotLinearRegression:
        """The regression $\\tau = Y_b(q, \\dot q, \\ddot q)\\,\\theta_b$ over samples."""
        return RobotLinearRegression(self)

    def to_base(self, theta_full: Any) -> np.ndarray:
        """Base parameters $K\\theta$ of full vectors, shape (..., n_full) -> (..., n)."""
        th = np.asarray(theta_full, dtype=float)
        if th.shape[-1:] != (self.n_full,):
            raise SettingError(
                f"theta_full must end in an axis of {self.n_full} (full parameters), got "
                f"shape {th.shape}"
            )
        return th @ self.base_map.T

    def full_from_base(self, theta_base: Any) -> np.ndarray:
        r"""A full vector that acts as the base vector ``theta_base``: $\theta_b$ on
        the kept columns (`base_columns`), 0 elsewhere, shape (..., n) ->
        (..., n_full).

        Since $K$ is the identity on the kept columns, $K\theta = \theta_b$
        and $Y(q, \dot q, \ddot q)\,\theta = Y_b(q, \dot q, \ddot q)\,\theta_b$ for
        every state: what a controller written on the full regressor (e.g.
        [`ComputedTorque`][hopfield_id.control.ComputedTorque]) needs to run on a base-parameter
        estimate. It is not a physical parameter set (the dropped parameters are 0).
        """
        tb = np.asarray(theta_base, dtype=float)
        if tb.shape[-1:] != (self.n_parameters,):
            raise SettingError(
                f"theta_base must end in an axis of {self.n_parameters} (base parameters), "
                f"got shape {tb.shape}"
            )
        out = np.zeros((*tb.shape[:-1], self.n_full))
        out[..., self.base_columns] = tb
        return out

    # -- payload -----------------------------------------------------------------------------
    @property
    def payload_map(self) -> np.ndarray:
        """$K_p$ (n, 10): a payload $\\theta_p$ changes the base parameters by
        $K_p\\theta_p$ (the last link's columns of $K$)."""
        return np.array(self.base_map[:, self._n_rigid - 10 : self._n_rigid])

    @cached_property
    def payload_identifiable(self) -> tuple[str, ...]:
        """Payload parameters recoverable from a base-parameter change: those whose unit
        vector lies in the row space of $K_p$ (to 1e-9)."""
        Kp = self.payload_map
        proj = np.linalg.pinv(Kp) @ Kp
        ok = np.linalg.norm(np.eye(10) - proj, axis=0) < 1e-9
        return tuple(n for n, k in zip(INERTIAL_NAMES, ok, strict=True) if k)

    def payload_from_base_change(self, delta_theta_base: Any) -> np.ndarray:
        r"""Minimum-norm payload $K_p^{+}\Delta\theta_b$; exact for the components in
        [`payload_identifiable`][hopfield_id.robots.RobotModel.payload_identifiable] (e.g. the
        mass), a projection for the others."""
        d = np.asarray(delta_theta_base, dtype=float)
        if d.shape[-1:] != (self.n_parameters,):
            raise SettingError(
                f"delta_theta_base must end in an axis of {self.n_parameters}, got {d.shape}"
            )
        return d @ np.linalg.pinv(self.payload_map).T

    @property
    def pinocchio_model(self) -> Any:
        """The (reduced) Pinocchio model the regressors come from."""
        return self._pm

    @property
    def regressed(self) -> tuple[str, ...]:
        """Not available: the estimators fed the measured signals (``ekf``,
        ``highorder_hopfield``, ``nonlinear_gradient``) need a gray-box model's symbolic
        equations, which a robot model does not have.

        Raises
        ------
        SettingError
            Always, naming the regression estimators to use instead.
        """
        raise SettingError(
            f"robot model {self.name!r} has a numeric regression tau = Y(q, qd, qdd) theta, "
            "not the symbolic equations the signal-family estimators (ekf, highorder_hopfield, "
            "nonlinear_gradient) need; use a regression estimator (hopfield, rls, kf, "
            "gradient, ...)")

    @property
    def regression_outputs(self) -> tuple[str, ...]:
        """Names of the regressed outputs, one per joint: the torques ``tau1..tauN``
        (the names [`EstimationResult`][hopfield_id.simulation.EstimationResult] gives its
        columns)."""
        return self.signals[3 * self.n_joints :]

    def regression_description(self) -> dict[str, Any]:
        """What identifies this regression, JSON-serialisable (for checkpoint fingerprints).

        Two models with equal descriptions give equal regressors and boxes: the joints, the
        friction kinds and bounds, the payload bounds, the base-parameter map, the base box
        and nominal values, and a hash of the base regressor at four fixed states (which
        covers the kinematics, joint axes and gravity). Floats are compared exactly
        (``float.hex`` and raw bytes): resuming a checkpoint bit for bit needs bit-identical
        regressors, so even a last-bit change (e.g. another Pinocchio build) is a different
        model.
        """
        q, qd, qdd = self.random_states(4, np.random.default_rng(20240614))
        h = hashlib.sha256()
        for k in range(4):
            h.update(np.ascontiguousarray(self.regressor(q[k], qd[k], qdd[k])).tobytes())
        h.update(np.ascontiguousarray(self.link_parameters_nominal).tobytes())

        def hexes(a: Any) -> list[str]:
            return [float(v).hex() for v in np.asarray(a, dtype=float).ravel()]

        return {
            "kind": "robot",
            "name": self.name,
            "joints": list(self.joint_names),
            "regressor_sha256": h.hexdigest(),
            "friction": list(self.friction),
            "friction_bounds": {k: [hexes(lo), hexes(hi)]
                                for k, (lo, hi) in sorted(self.friction_bounds.items())},
            "payload": None if self.payload is None else [self.payload.mass.hex(),
                                                          self.payload.radius.hex()],
            "margin": self.margin.hex(),
            "base_columns": [int(c) for c in self.base_columns],
            "base_map_sha256": hashlib.sha256(
                np.ascontiguousarray(self.base_map).tobytes()).hexdigest(),
            "box": [hexes(self.box.lower), hexes(self.box.upper)],
            "nominal": hexes(self.theta_nominal),
        }

    def __repr__(self) -> str:
        return (
            f"RobotModel(name={self.name!r}, joints={self.n_joints}, full={self.n_full}, "
            f"base={self.rank}, friction={self.friction}, payload={self.payload})"
        )



def _urdf_without(path: Path, links: Sequence[str]) -> tuple[str, tuple[str, ...]]:
    """The URDF text of ``path`` without ``links`` and the subtrees below them, and the
    names of the joints removed with them."""
    import xml.etree.ElementTree as ET

    if isinstance(links, str) or not isinstance(links, (Sequence, set, frozenset)):
        raise SettingError(f"without must be a sequence of link names, got {links!r}")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ModelError(f"could not read URDF {str(path)!r}: {exc}") from None
    names = {link.get("name") for link in root.findall("link")}
    unknown = [name for name in links if name not in names]
    if unknown:
        close = difflib.get_close_matches(str(unknown[0]), sorted(n for n in names if n), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ModelError(f"without: {unknown[0]!r} is not a link of {path.name}{hint}")
    children: dict[str, list[str]] = {}
    for joint in root.findall("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if parent is not None and child is not None:
            children.setdefault(str(parent.get("link")), []).append(str(child.get("link")))
    has_parent = {c for cs in children.values() for c in cs}
    roots = [name for name in links if name not in has_parent]
    if roots:
        raise ModelError(f"without: {roots[0]!r} is the root link of {path.name}; removing it "
                         "would remove the whole robot")
    drop: set[str] = set()
    todo = list(links)
    while todo:
        link = todo.pop()
        if link not in drop:
            drop.add(link)
            todo.extend(children.get(link, []))
    for link in list(root.findall("link")):
        if link.get("name") in drop:
            root.remove(link)
    removed = []
    for joint in list(root.findall("joint")):
        child = joint.find("child")
        if child is not None and child.get("link") in drop:
            removed.append(str(joint.get("name")))
            root.remove(joint)
    return ET.tostring(root, encoding="unicode"), tuple(removed)


def _friction_kinds(friction: Sequence[str]) -> tuple[str, ...]:
    if isinstance(friction, str):
        raise SettingError(
            f"friction must be a sequence of kinds, e.g. ('viscous', 'coulomb'), got {friction!r}"
        )
    kinds = []
    for k in friction:
        if k not in FRICTION_KINDS:
            close = difflib.get_close_matches(str(k), FRICTION_KINDS, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise SettingError(
                f"friction: unknown kind {k!r}{hint} Known kinds: {', '.join(FRICTION_KINDS)}"
            )
        if k in kinds:
            raise SettingError(f"friction: {k!r} is listed twice")
        kinds.append(k)
    # Columns are always appended in the canonical order, whatever order was given.
    return tuple(k for k in FRICTION_KINDS if k in kinds)


class RobotLinearRegression:
    """The regression of a [`RobotModel`][hopfield_id.robots.RobotModel] over recorded samples.

    Attributes
    ----------
    model : RobotModel
    m : int
        Outputs per sample (joint torques).
    n : int
        Base parameters.
    """

    def __init__(self, model: RobotModel) -> None:
        self.model = model
        self.m = model.n_joints
        self.n = model.n_parameters

    @property
    def signals(self) -> tuple[str, ...]:
        """Signal names, the column order of the sample matrix."""
        return self.model.signals

    def samples(self, signals: Any) -> RegressionSamples:
        """Regression samples $A_k = Y_b(q_k, \\dot q_k, \\ddot q_k)$, $y_k = \\tau_k$.

        Parameters
        ----------
        signals : ndarray, shape (S, 4N)
            Columns in the order of [`signals`][hopfield_id.robots.RobotLinearRegression.signals].

        Returns
        -------
        RegressionSamples
            ``A`` (S, N, n) and ``y`` (S, N).
        """
        Z = np.asarray(signals, dtype=float)
        p = len(self.signals)
        if Z.ndim != 2 or Z.shape[1] != p:
            raise DataError(
                f"signals must have shape (S, {p}) with columns {', '.join(self.signals)}; "
                f"got shape {Z.shape}"
            )
        if Z.shape[0] == 0:
            raise DataError("signals is empty: need at least one sample")
        if not np.all(np.isfinite(Z)):
            row, col = np.argwhere(~np.isfinite(Z))[0]
            raise DataError(
                f"signals contain a non-finite value at sample {row}, signal "
                f"{self.signals[col]!r}; clean or drop such samples first"
            )
        N = self.m
        A = self.model.regressors(Z[:, :N], Z[:, N : 2 * N], Z[:, 2 * N : 3 * N])
        y = np.ascontiguousarray(Z[:, 3 * N :])
        return RegressionSamples(A=A, y=y)
