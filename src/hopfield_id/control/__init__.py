"""Controllers for the closed loop, and python-control interoperability.

The layer after ``simulation``: controllers implement
[`AbstractController`][hopfield_id.simulation.closed_loop.AbstractController] and run in
`simulate_closed_loop`.

* [`ComputedTorque`][hopfield_id.control.ComputedTorque] — computed torque on a gray-box model:
  certainty equivalence on
  the loop's estimate (``theta=None``), fixed parameters (the lower bar), or a known
  schedule;
* [`SlotineLi`][hopfield_id.control.SlotineLi] — the direct adaptive controller of Slotine & Li
  (1987) with its own
  adaptation law (the classical anchor);
* [`MultisineReference`][hopfield_id.control.MultisineReference] — smooth references with exact
  derivatives;
* [`estimator_system`][hopfield_id.control.estimator_system],
  [`controller_system`][hopfield_id.control.controller_system] — discrete-time
  ``control.NonlinearIOSystem`` objects for python-control diagrams (optional extra
  ``control``), and [`system_response`][hopfield_id.control.system_response], the
  simulation of such a diagram with its initial state checked
  ([`system_initial_state`][hopfield_id.control.system_initial_state]).
"""

from .computed_torque import ComputedTorque, pd_gains
from .pycontrol import controller_system, estimator_system, system_initial_state, system_response
from .reference import MultisineReference
from .slotine_li import SlotineLi, sliding_gains
from .structure import MechanicalStructure

__all__ = [
    "ComputedTorque",
    "MechanicalStructure",
    "MultisineReference",
    "SlotineLi",
    "controller_system",
    "estimator_system",
    "pd_gains",
    "sliding_gains",
    "system_initial_state",
    "system_response",
]
