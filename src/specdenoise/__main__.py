"""``specdenoise <stage> …``: one subcommand per pipeline stage (``--help`` on each)."""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import signal
import sys

from specdenoise.errors import SpecdenoiseError

# Stage modules, each with add_parser(subparsers); imported lazily so that
# ``specdenoise split`` does not pay for importing torch or Mitsuba.
STAGES = {
    "render": "specdenoise.render",
    "reference-mean": "specdenoise.render",
    "split": "specdenoise.split",
    "preview": "specdenoise.preview",
    "compose": "specdenoise.compose",
    "denoise": "specdenoise.denoise",
    "metrics": "specdenoise.metrics",
    "tables": "specdenoise.tables",
    "runtime": "specdenoise.runtime",
    "figures": "specdenoise.figures",
    "train": "specdenoise.train",
    "export": "specdenoise.export",
}


class OneLineErrors(argparse.ArgumentParser):
    """A bad option is one line (argparse prints the whole usage first by default)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser(stages: dict[str, str] = STAGES) -> argparse.ArgumentParser:
    parser = OneLineErrors(prog="specdenoise", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="stage", required=True, metavar="STAGE")
    for module in dict.fromkeys(stages.values()):
        importlib.import_module(module).add_parser(sub)
    return parser


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that everything unwinds as for Ctrl-C."""


def terminated(signum, frame) -> None:
    raise Terminated(signum)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    # Import only the requested stage's module when we can tell which it is.
    requested = next((a for a in argv if not a.startswith("-")), None)
    stages = {requested: STAGES[requested]} if requested in STAGES else STAGES
    args = build_parser(stages).parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
    )
    # SIGTERM (a scheduler's cancel, a killed workflow) unwinds like Ctrl-C, so the
    # atomic writers (specdenoise.files.atomic_path) remove their temporary files.
    signal.signal(signal.SIGTERM, terminated)
    try:
        args.func(args)
    except SpecdenoiseError as exc:
        print(f"specdenoise {args.stage}: error: {exc}", file=sys.stderr)
        return 2
    # What no stage checked up front (a path the OS refuses): one line, not a traceback.
    except OSError as exc:
        if args.verbose:
            raise
        # A rename's error names its source first and its target second: the target.
        name = exc.filename2 or exc.filename
        where = f"{os.fsdecode(name)}: " if name else ""
        print(f"specdenoise {args.stage}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    # Ctrl-C or a scheduler's cancel: the atomic writers have removed their temporaries.
    except KeyboardInterrupt:
        print(
            f"specdenoise {args.stage}: interrupted (SIGINT); unfinished outputs removed",
            file=sys.stderr,
        )
        return 128 + signal.SIGINT
    except Terminated:
        print(
            f"specdenoise {args.stage}: terminated (SIGTERM); unfinished outputs removed",
            file=sys.stderr,
        )
        return 128 + signal.SIGTERM
    return 0


if __name__ == "__main__":
    sys.exit(main())
