"""``hopfield-id weights MODEL --order R``: the high-order network's weights and biases.

JSON schema (``--json``, Taylor variant)::

    {"parameters": [names], "signals": [names], "lyapunov_scale": kappa,
     "expansion_point": {"<param>": value},
     "bias": {"<param>": "<expr>"}, "weights": {"<p1>,<p2>[,<p3>...]": "<expr>"}}

Expressions are in SymPy syntax over the model's signal names, only non-zero entries, one
entry per multiset of indices (the value of the symmetric tensor there). The weights are
in the paper's coordinates (deviations from the expansion point, unscaled) unless
``--scaled`` asks for the hypercube coordinates the network runs in. The exact variant has
no weight tensors; ``--variant exact`` prints ``{"parameters", "signals",
"lyapunov_scale", "variant": "exact", "lyapunov": "<V>", "net": {"<param>": "<expr>"}}``
in the deviations $\\delta$ (symbols ``delta_<param>``) around the nominal point.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from ..errors import HopfieldIDError
from ..model.expansion import DEFAULT_MAX_TERMS, check_kappa
from ..model.weights import exact_network, network_weights

NAME = "weights"


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the sub-command."""
    p = subparsers.add_parser(
        NAME,
        help="print the weights and biases of a model's high-order Hopfield network",
        description=(
            "Expand MODEL's prediction error in the parameters (Taylor order R around the "
            "nominal point) and print the weights and biases of the high-order Hopfield "
            "network whose Lyapunov function is kappa*||e||^2 (paper Eq. 5-6, 1/j! factors, "
            "one entry per multiset of indices)."
        ),
    )
    p.add_argument("model", help="built-in model name (nonlip, manipulator) or a .toml file")
    p.add_argument("--order", type=int, default=None,
                   help="Taylor order R >= 1 (required for --variant taylor)")
    p.add_argument("--variant", choices=["taylor", "exact"], default="taylor",
                   help="truncated Taylor energy (default) or the exact squared error")
    p.add_argument("--kappa", type=float, default=1.0, choices=[1.0, 0.5],
                   help="Lyapunov scale: V = kappa*||e||^2 (default 1, as in the paper's Eq. 12)")
    p.add_argument("--scaled", action="store_true",
                   help="weights in the hypercube coordinates s (theta = c + D s) of the box")
    p.add_argument("--expansion-point", default=None, metavar="V1,V2,...",
                   help="Taylor expansion point theta_0, full parameter values in model order "
                        "(default: the nominal values; 0,0 for nonlip reproduces the setting "
                        "of the paper's Eq. 12-13)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--max-terms", type=int, default=DEFAULT_MAX_TERMS,
                   help=f"size guard on the number of weight terms (default {DEFAULT_MAX_TERMS})")


def run(args: argparse.Namespace) -> int:
    """Print the weights; returns a process exit code."""
    from ..model.builtin import resolve_model

    try:
        model = resolve_model(args.model)
        kappa = check_kappa(args.kappa)
        if args.variant == "exact":
            if args.order is not None or args.scaled:
                raise HopfieldIDError("--order and --scaled do not apply to --variant exact")
            doc = exact_network(model, kappa)
            if args.json:
                print(json.dumps(doc, indent=2))
            else:
                print(f"exact variant, V = {doc['lyapunov']}")
                for p, expr in doc["net"].items():
                    print(f"net[{p}] = {expr}")
            return 0
        if args.order is None:
            raise HopfieldIDError("--order R is required for --variant taylor")
        point = None
        if args.expansion_point is not None:
            try:
                point = [float(v) for v in args.expansion_point.split(",")]
            except ValueError:
                raise HopfieldIDError(
                    f"--expansion-point must be {model.n_parameters} comma-separated numbers, "
                    f"got {args.expansion_point!r}"
                ) from None
            if not all(math.isfinite(v) for v in point):
                raise HopfieldIDError(
                    f"--expansion-point must be finite numbers, got {args.expansion_point!r}"
                )
            if len(point) != model.n_parameters:
                raise HopfieldIDError(
                    f"--expansion-point needs {model.n_parameters} values "
                    f"({', '.join(model.parameter_names)}), got {len(point)}"
                )
        w = network_weights(model, order=args.order, kappa=kappa, scaled=args.scaled,
                            expansion_point=point, max_terms=args.max_terms)
    except HopfieldIDError as exc:
        print(f"hopfield-id weights: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(w.to_json_dict(), indent=2))
    else:
        print(w.table())
    return 0
