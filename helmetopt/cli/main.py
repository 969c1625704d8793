"""Entry point: ``helmetopt <command> ...``. Each command module has ``register``."""

import argparse
import sys

from . import drop, evaluate, export, metrics, neck, ocp, optimize, sweep
from ._common import fail, run_command

COMMANDS = [drop, evaluate, metrics, ocp, optimize, export, sweep, neck]


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        fail(message)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="helmetopt", description="Differentiable helmet energy-absorber design.")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for module in COMMANDS:
        module.register(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    return run_command(args)
