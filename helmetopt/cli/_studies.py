"""What the commands that run design studies (``optimize``, ``pareto``) share: the
configuration with the command line's overrides, the starting design (a liner's, for a
liner study), and the keys of each design file they write."""

import dataclasses

from ..io.config import LINER_MODEL, SCENARIO_KEYS
from ..io.results import design_record
from ._common import fail
from ._runs import read_checked_any_design, read_checked_design


def overridden(config, args):
    """The configuration with the command-line overrides applied (``--head``,
    ``--matrix``, ``--model``, ``--iterations``, ``--stroke``, ``--init``; a command
    without ``--head`` or ``--stroke`` leaves them out of ``args``); one that the scenario
    would ignore, or that a liner cannot take, exits 2."""
    head, stroke = getattr(args, "head", None), getattr(args, "stroke", None)
    kind = config.scenario.kind
    for flag, value in (("--head", head), ("--matrix", args.matrix), ("--model", args.model)):
        if value is not None and flag.lstrip("-") not in SCENARIO_KEYS[kind]:
            fail(
                f'{flag} {value} does not apply to [scenario] kind = "{kind}"; '
                f"the {kind} scenario reads: {', '.join(SCENARIO_KEYS[kind])}"
            )
    if args.matrix is not None:
        config = dataclasses.replace(config, scenario=dataclasses.replace(config.scenario, matrix=args.matrix))
    if head:
        config = dataclasses.replace(config, scenario=dataclasses.replace(config.scenario, head=head))
    if args.model is not None:
        config = dataclasses.replace(config, scenario=dataclasses.replace(config.scenario, model=args.model))
    if args.iterations is not None:
        if args.iterations < 0:
            fail(f"--iterations must be >= 0, got {args.iterations}")
        config = dataclasses.replace(
            config, optimizer=dataclasses.replace(config.optimizer, adam_iterations=args.iterations)
        )
    if stroke and config.design.liner:
        fail(
            f"--stroke {stroke:g} fixes one stroke for every location; a liner's regions have their own: "
            'freeze them with [design] train = ["schedule", "area_scale"], or bound them with [design] '
            "min_stroke_m/max_stroke_m"
        )
    if args.model is not None and config.design.liner and args.model != LINER_MODEL:
        fail(f"--model {args.model}: a liner is optimised on the 3-D model; give --model {LINER_MODEL} or leave it out")
    if stroke:
        design = dataclasses.replace(config.design, min_stroke_m=stroke, max_stroke_m=stroke, initial_stroke_m=stroke)
        config = dataclasses.replace(config, design=design)
    if args.init is not None:
        config = dataclasses.replace(config, design=dataclasses.replace(config.design, init=str(args.init)))
    return config


def study_start(config, init):
    """The starting design (``start`` of :func:`~helmetopt.optimize.study.run_study`, None:
    the configured one), and for a liner study the liner design file it comes from (the
    default liner; the ``--init`` or ``[design] init`` liner; a per-location one mapped
    onto the default layout, docs/liner.md) and its regions' names (else None, None).
    ``init``: the ``--init`` file as read, if any."""
    from ..io.liner_design import as_liner, default_liner_design

    path = config.design.init
    if not config.design.liner:
        return (read_checked_design(path).starting_design if path else None), None, None
    if not path:
        liner = default_liner_design()
        return None, liner, liner.region_names
    liner = as_liner(init if init is not None else read_checked_any_design(path))
    return (lambda names, bounds: liner.starting_liner(bounds)), liner, liner.region_names


def study_record(design, names, liner_file) -> dict:
    """The design's keys of its file: a per-location design's (:func:`design_record`), or
    a liner's (``helmetopt-design/2``: ``liner_file``'s dampers and regions with
    ``design``'s schedules and strokes)."""
    if liner_file is None:
        return design_record(design, names)
    written = dataclasses.replace(liner_file, liner=design, metadata={})
    return written.record() | ({"optimised_from": liner_file.source} if liner_file.source else {})
