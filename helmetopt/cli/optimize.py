"""``helmetopt optimize``: the design optimiser (issue: design optimiser, not yet built)."""

from ._common import fail


def register(commands) -> None:
    parser = commands.add_parser("optimize", help="optimise a fluid-damper design (not yet available)")
    parser.set_defaults(run=run)


def run(args) -> int:
    fail("'helmetopt optimize' is not available yet: the design optimiser is still being built", code=1)
