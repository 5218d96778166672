"""The ``workbench model`` subcommands (``check``, ``new``): their argparse registration and
handlers, kept here so that `workbench.cli` only registers them (imports are deferred: building
the parser loads neither pinocchio nor DART)."""

from __future__ import annotations

import argparse


def _cmd_check(args: argparse.Namespace) -> int:
    from workbench.report.model_check import check_command

    return check_command(args.file, dart=not args.no_dart)


def _cmd_new(args: argparse.Namespace) -> int:
    from workbench.report.model_new import new_command

    return new_command(args.urdf, args.out, force=args.force)


def add_model_parser(sub) -> None:
    """``workbench model check FILE`` and ``workbench model new URDF``."""
    mod = sub.add_parser("model", help="robot model files: check one, or start one from a URDF")
    msub = mod.add_subparsers(dest="model_command", required=True)
    chk = msub.add_parser("check", help="can this robot walk? mass, leg length, reachable COM "
                          "heights, largest stride, stands 2 s and walks 4 steps in DART; one "
                          "line per problem, exit 2")
    chk.add_argument("file", help="robot model TOML (or a name of models/)")
    chk.add_argument("--no-dart", action="store_true", help="skip the DART stand and walk")
    chk.set_defaults(func=_cmd_check)
    new = msub.add_parser("new", help="write a model file to start from, guessed from a URDF "
                          "(feet, soles, leg chains, posture, COM height; each guess commented)")
    new.add_argument("urdf", help="URDF file (package:// meshes resolved from example-robot-"
                     "data or the URDF's package directory)")
    new.add_argument("--out", help="model file to write (default: <robot name>.toml here)")
    new.add_argument("--force", action="store_true", help="replace an existing --out")
    new.set_defaults(func=_cmd_new)
