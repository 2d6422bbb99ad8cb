"""Sub-commands of the ``hopfield-id`` command line.

Each module defines ``add_parser(subparsers)`` and ``run(args) -> int``.
"""
