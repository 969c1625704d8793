"""``helmetopt liner-design``: write a liner design file (``helmetopt-design/2``): the
default helmet, or a per-location design mapped onto the default layout
(:mod:`helmetopt.io.liner_design`)."""

from pathlib import Path

from ._common import emit, fail


def register(commands) -> None:
    parser = commands.add_parser(
        "liner-design", help="write a liner design: dampers at positions on the head, in regions"
    )
    parser.add_argument("-o", "--output", type=Path, required=True, help="liner design file to write, e.g. liner.json")
    parser.add_argument(
        "--from",
        dest="source",
        metavar="DESIGN.json",
        help="map this per-location design (design.json of 'helmetopt optimize') onto the default layout's dampers "
        "(default: the default helmet, the closed-form schedule of eq. 7 for each region's stroke)",
    )
    parser.add_argument("--force", action="store_true", help="overwrite an existing output file")
    parser.add_argument("--json", action="store_true", help="print one JSON object (file, dampers, regions)")
    parser.set_defaults(run=run)


def run(args) -> int:
    from .._atomic import write_text_atomic
    from ..io.liner_design import as_liner, default_liner_design, liner_text
    from ._runs import read_checked_any_design

    if args.output.is_dir():
        fail(f"-o {args.output} is a folder; give a file path such as {args.output / 'liner.json'}")
    if args.output.exists() and not args.force:
        fail(f"{args.output} exists; use --force to overwrite it, or give another -o")
    if not args.output.parent.is_dir():
        fail(f"-o {args.output}: folder {args.output.parent} does not exist; create it first")
    if args.source is not None and Path(args.source).resolve() == args.output.resolve():
        fail(f"-o {args.output} is the --from design itself; give another output path")
    liner = default_liner_design() if args.source is None else as_liner(read_checked_any_design(args.source))
    write_text_atomic(args.output, liner_text(liner))
    regions = liner.regions()
    payload = {
        "output_file": str(args.output),
        "from": args.source,
        "layout": liner.layout,
        "num_dampers": len(liner.damper_ids),
        "regions": [
            {
                "name": region["name"],
                "dampers": [row["id"] for row in liner.dampers() if row["region"] == region["name"]],
                "max_stroke_m": region["max_stroke_m"],
                "k_h": region["k_h"],
            }
            for region in regions
        ],
    }
    emit(payload, args.json, _render)
    return 0


def _render(p: dict) -> str:
    lines = [f"wrote {p['output_file']}: {p['num_dampers']} dampers in {len(p['regions'])} region(s)"]
    lines += [
        f"  region {r['name']:<8} stroke {r['max_stroke_m'] * 1e3:.2f} mm, k_h {r['k_h']:.4g} N s^2 m^2: "
        f"{', '.join(r['dampers'])}"
        for r in p["regions"]
    ]
    return "\n".join(lines)
