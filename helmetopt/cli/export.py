"""``helmetopt export-lsdyna``: a design.json as LS-DYNA MAT_070 cards and curves."""

from pathlib import Path

from ._common import LazyChoices


def register(commands) -> None:
    parser = commands.add_parser("export-lsdyna", help="write a design as an LS-DYNA keyword file (MAT_070)")
    parser.add_argument("design", type=Path, help="design.json written by 'helmetopt optimize'")
    parser.add_argument("-o", "--output", type=Path, required=True, help="keyword file to write, e.g. damper.k")
    parser.add_argument(
        "--units",
        choices=LazyChoices("helmetopt.io.lsdyna", "UNIT_SYSTEMS"),
        metavar="UNITS",
        default="SI",
        help="unit system: %(choices)s (default SI)",
    )
    parser.set_defaults(run=run)


def run(args) -> int:
    from ..io.design import read_design
    from ..io.lsdyna import keyword_text

    locations = read_design(args.design).locations()
    args.output.write_text(keyword_text(locations, args.units))
    print(f"wrote {args.output} ({len(locations)} damper(s), units {args.units})")
    return 0
