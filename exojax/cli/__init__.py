"""Command line: one subcommand per job (``exojax run | optimize | sweep | render | bench``).

Each subcommand lives in its own module with ``add_arguments(parser)`` and ``main(args)``; the
human options (motion, GRF, subject, filtering, step) are shared by all of them.
"""
from __future__ import annotations

import argparse
import importlib
import math
import os
import sys
import traceback
import warnings
from pathlib import Path

from exojax.errors import InputError

# subcommand -> (module, one-line help); each module has add_arguments(parser) and main(args)
COMMANDS = {
    "run": ("exojax.cli.run", "run cases on a motion (default: the embedded running cycle)"),
    "optimize": ("exojax.cli.optimize", "gradient-based exoskeleton design optimization -> design.json"),
    "sweep": ("exojax.cli.sweep", "sweep design parameters: every design's metrics in one table, resumable"),
    "bench": ("exojax.cli.bench", "run the benchmark suite -> benchmarks/RESULTS.md"),
    "render": ("exojax.cli.render", "render the paper's Figures 1-4 and a video of the gait cycle (headless)"),
}


def finite(text):
    """argparse type: a finite float (NaN and inf are usage errors)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return v


def names(text, option):
    """A comma-separated list option: () where it is not given (its default), an InputError where
    it is given with no name."""
    if text is None:
        return ()
    out = tuple(t.strip() for t in text.split(",") if t.strip())
    if not out:
        raise InputError(option, "no names given")
    return out


def add_human_options(p):
    """Options that define the human and the motion, shared by every subcommand."""
    p.add_argument("--motion", type=Path, help="OpenSim .mot/.sto coordinates (IK result)")
    p.add_argument("--grf", type=Path, help="measured GRF .mot (validation and gait events)")
    p.add_argument("--mass", type=finite, help="subject mass (kg); default from --model or the default motion")
    p.add_argument("--model", type=Path, help="subject's scaled OpenSim model (.osim): segment lengths and inertia")
    p.add_argument("--cutoff", type=finite, default=12.0, help="low-pass cutoff for kinematics and GRF (Hz)")
    p.add_argument("--dt", type=finite, default=0.001, help="simulation step (s)")
    p.add_argument("--design", type=Path, help="JSON file overriding exoskeleton design parameters")


def lead_in(text):
    """argparse type of --lead-in: 'auto' or a finite number of seconds."""
    return text if text == "auto" else finite(text)


def add_lead_in_option(p):
    p.add_argument("--lead-in", type=lead_in, default="auto", metavar="S|auto",
                   help="simulated time before the reported gait cycle (exo start-up transient), s; auto "
                        "(default): the design's slowest strap mode settled to 0.1 %%, at most 1 s")


def check_lead_in(value):
    if value != "auto" and not value >= 0:
        raise InputError("--lead-in", f"lead-in must be >= 0 s or auto, got {value}")


def add_recruitment_options(p):
    """Muscle recruitment options, shared by run, sweep, optimize and render."""
    p.add_argument("--recruitment", default="static",
                   help="muscle recruitment: static (the paper's static optimization, rigid tendons) or "
                        "dynamic (activation dynamics over the cycle, compliant tendons)")
    p.add_argument("--reserve-weight", type=finite, default=100.0,
                   help="w of the recruitment cost sum a^2 + w |reserve torque (Nm)|^2: the paper's 100; "
                        "1 is Moco's reserves of optimal force 1 Nm; lower w lets fewer muscles saturate")
    p.add_argument("--knee-weight", type=finite, default=0.0,
                   help="adds this x (axial knee joint reaction force / body weight)^2 per knee to the "
                        "recruitment cost, as Moco's MocoJointReactionGoal (default 0: the paper's cost)")
    p.add_argument("--reserve-limit", type=finite, metavar="NM",
                   help="dynamic recruitment: every reserve torque within this many Nm on every frame "
                        "(a constraint of the QP, as a Moco path constraint)")
    p.add_argument("--knee-limit", type=finite, metavar="BW",
                   help="dynamic recruitment: each knee's axial joint reaction force within this many "
                        "body weights on every frame (a constraint of the QP)")


def recruitment_options(args):
    """The recruitment options of parsed arguments (or of optimize Settings, which has the same
    fields) as Study (and sweep Setup / optimize Settings) keyword arguments."""
    return {"recruitment": args.recruitment, "reserve_weight": args.reserve_weight, "knee_weight": args.knee_weight,
            "reserve_limit": args.reserve_limit, "knee_limit": args.knee_limit}


def check_recruitment_options(args):
    from exojax.muscles.recruitment import check_options
    check_options(args.recruitment, args.reserve_weight, args.knee_weight, args.reserve_limit, args.knee_limit)


def check_human_options(args):
    """Validate the shared options before any computation."""
    if args.mass is not None and not args.mass > 0:
        raise InputError("--mass", f"subject mass must be positive, got {args.mass}")
    if args.motion is None and args.grf is not None:
        raise InputError("--grf", "measured GRF needs the matching --motion")
    if not 0 < args.dt <= 0.02:
        raise InputError("--dt", f"time step must be in (0, 0.02] s, got {args.dt}")
    if not args.cutoff > 0:
        raise InputError("--cutoff", f"cutoff must be positive, got {args.cutoff} Hz")
    for path in (args.motion, args.grf, args.model, args.design):
        if path is not None and not path.is_file():
            raise InputError(path, "is a directory" if path.is_dir() else "file not found")


class _Parser(argparse.ArgumentParser):
    """Usage mistakes end like every bad input: one line, exit status 2."""

    def error(self, message):
        print(f"exojax: error: {' '.join(message.split())}", file=sys.stderr)
        raise SystemExit(2)


def _parser():
    p = _Parser(prog="exojax", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    for name, (module, help_) in COMMANDS.items():
        sp = sub.add_parser(name, help=help_)
        add_human_options(sp)
        sp.add_argument("--debug", action="store_true", help="print the traceback of internal errors")
        importlib.import_module(module).add_arguments(sp)
    return p


def _warn_line(message, category, filename, lineno, file=None, line=None):
    print(f"exojax: warning: {message}", file=sys.stderr)


# commands whose process may end without the interpreter's teardown (0.6-1 s of freeing compiled
# programs): every output is written and closed when main returns, and no service (Ray, orbax's
# background saves) is left to shut down
FAST_EXIT = ("run",)


def entry():
    """The console command: main(), then exit."""
    sys.exit(main(fast_exit=True))


def main(argv=None, fast_exit=False):
    try:
        args = _parser().parse_args(argv)
    except SystemExit as e:      # usage errors (one line, above) and --help
        return e.code
    code = _dispatch(args)
    if fast_exit and args.command in FAST_EXIT:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def _dispatch(args):
    warnings.showwarning = _warn_line
    try:
        check_human_options(args)
        importlib.import_module(COMMANDS[args.command][0]).main(args)
    except InputError as e:
        print(f"exojax: error: {e}", file=sys.stderr)
        return 2
    except Exception as e:  # noqa: BLE001 -- a bug, not the input: one line (the traceback with --debug), exit 1
        if args.debug:
            traceback.print_exc()
        print(f"exojax: error: internal error: {type(e).__name__}: {' '.join(str(e).split())}"
              + ("" if args.debug else " (--debug prints the traceback)"), file=sys.stderr)
        return 1
    return 0

