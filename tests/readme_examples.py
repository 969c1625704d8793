"""The ``helmetopt`` commands of the user guide (the README and the docs site's pages,
:data:`GUIDE`), and how a test runs one: in-process, in the current folder, as a user
would type it but for its size. ``tests/test_readme.py`` runs the quick ones; a test that
already compiles a command's program runs that command beside its own work
(:data:`RUN_ELSEWHERE` names it), so the guide's example costs no compile of its own.

How big a run is (a million impacts, fifty Adam iterations) is the user's choice, not
what the example shows; the test checks that the command as written parses, runs,
writes what the guide says it writes and, under ``--json``, prints one JSON object.
So :data:`SIZES` sets the size flags of a command to small values, given or not
(the sweep's default chunk of 4096 impacts is a size too); every other word runs as
the guide has it.
"""

import json
import re
import shlex
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
GUIDE = {
    path.relative_to(ROOT).as_posix(): path.read_text()
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
}
"""Page (path from the repository root) -> text: the README, then every page of the docs
site (``docs/``, built by mkdocs.yml), in that order; the tests treat their examples alike."""

OUTPUT = {"--formulation paper": "DEGENERATE"}
"""Command fragment -> text its output must hold (what the guide's comment promises)."""


def blocks(language: str, text: str | None = None) -> list[str]:
    """The ```language code blocks of ``text``, or of every :data:`GUIDE` page in order."""
    texts = list(GUIDE.values()) if text is None else [text]
    return [block for page in texts for block in re.findall(rf"```{language}\n(.*?)```", page, flags=re.S)]


def _commands() -> list[str]:
    """Every ``helmetopt ...`` command of the guide's bash blocks, comments dropped,
    continued lines joined, ``&&`` chains split."""
    commands = []
    for block in blocks("bash"):
        for line in block.replace("\\\n", " ").splitlines():
            for part in line.split("&&"):
                words = shlex.split(part, comments=True)
                if words and words[0] == "helmetopt":
                    commands.append(shlex.join(words))
    return commands


COMMANDS = _commands()

SIZES = {
    "sweep": {"--samples": "48", "--chunk": "24"},
    "optimize": {"--iterations": "2"},
    "fit-pad": {"--adam-steps": "0", "--lbfgs-steps": "0"},
}
"""Command -> size flag -> the value a test runs it with: two chunks of 24 impacts (two
processes need two chunks; 24, the matrix's tests, is the chunk of the held-out
validation in ``tests/test_cli_optimize_matrix.py``, so the guide's design sweep reuses its
program), two
Adam iterations, and a pad fit of no steps (it stays at its start and reports its
standard errors; the fit's steps compile programs no other test shares, and
``tests/test_padfit.py`` runs them through the library)."""


RUN_ELSEWHERE = {
    "helmetopt optimize": "test_cli_optimize_matrix.py::test_the_readme_s_main_job_writes_its_results",
    "helmetopt optimize --config my.toml": (
        "test_cli_optimize_matrix.py::test_matrix_optimize_reports_what_evaluate_gives_for_its_design"
    ),
    "helmetopt drop --head thim-ap": "test_cli_drop.py::test_the_readme_s_thim_drops_run",
    "helmetopt drop --design": "test_cli_drop.py::test_the_readme_s_design_drop_runs",
    "helmetopt drop --pad foam": "test_pad_rebound.py::test_the_readme_s_foam_drop_runs",
    "helmetopt compare results/design.json air": (
        "test_cli_optimize_matrix.py::test_matrix_optimize_reports_what_evaluate_gives_for_its_design"
    ),
    "helmetopt compare foam air --matrix": "test_cli_evaluate.py::test_the_readme_s_evaluations_run",
    "helmetopt evaluate --helmet beam": "test_cli_evaluate.py::test_the_readme_s_evaluations_run",
    "helmetopt evaluate --helmet liquid": "test_cli_evaluate.py::test_the_readme_s_evaluations_run",
    "helmetopt evaluate --helmet liquid --design": (
        "test_cli_optimize_matrix.py::test_matrix_optimize_reports_what_evaluate_gives_for_its_design"
    ),
    "helmetopt ocp --direction ap --speed 7.4": "test_ocp.py::test_the_readme_s_jax_ocps_run",
    "helmetopt export-lsdyna run1/design.json -o drop.k": "test_lsdyna_drop.py::test_the_readme_s_drop_deck_runs",
    "helmetopt drop --damper": "test_lsdyna_liner.py::test_the_guide_s_liner_drops_run",
    "helmetopt export-lsdyna liner.json -o drop_L090.k": ("test_lsdyna_liner.py::test_the_guide_s_liner_drops_run"),
    "helmetopt evaluate --helmet liquid --design liner.json": "test_liner_commands.py::evaluated",
    "helmetopt compare liner.json": "test_liner_commands.py::evaluated",
    "helmetopt sweep --design liner.json": (
        "test_liner_commands.py::test_sweep_takes_a_liner_whose_chunk_changes_nothing_but_the_speed"
    ),
    "helmetopt fit-pad": "test_padfit.py::test_fit_pad_cli_writes_the_fit_its_errors_and_a_plot",
    "helmetopt sweep --samples 100000 --helmet liquid": (
        "test_sweep.py::test_two_processes_merge_to_the_single_process_statistics"
    ),
    "helmetopt sweep --samples 1000000 --processes 2": (
        "test_sweep.py::test_two_processes_merge_to_the_single_process_statistics"
    ),
    "helmetopt sweep --samples 1000000 --design": (
        "test_cli_optimize_matrix.py::test_matrix_optimize_reports_what_evaluate_gives_for_its_design"
    ),
}
"""Command prefix -> the test (``file::function``) that runs those commands with
:func:`run_commands` (or :func:`scaled_commands`), sharing its compiled programs; a
command belongs to the longest prefix it starts with (:func:`owner`).
``tests/test_readme.py`` runs the commands no prefix names."""


def owner(command: str) -> str | None:
    """The longest :data:`RUN_ELSEWHERE` prefix ``command`` starts with (None: none)."""
    prefixes = [prefix for prefix in RUN_ELSEWHERE if command == prefix or command.startswith(prefix + " ")]
    return max(prefixes, key=len, default=None)


def scaled(command: str) -> list[str]:
    """The words of ``command`` after ``helmetopt``, with :data:`SIZES` applied: a size
    flag's value replaced where it is given, the flag added where it is not."""
    words = shlex.split(command)[1:]
    for flag, value in SIZES.get(words[0], {}).items():
        if flag in words:
            words[words.index(flag) + 1] = value
        else:
            words += [flag, value]
    return words


def _owned(prefix: str) -> list[str]:
    """The guide's commands that :data:`RUN_ELSEWHERE` ``prefix`` owns (at least one
    must), each once, in the guide's order."""
    commands = [command for command in dict.fromkeys(COMMANDS) if owner(command) == prefix]
    assert commands, f"the guide (README, docs/) has no command that {prefix!r} owns"
    return commands


def scaled_commands(prefix: str) -> list[list[str]]:
    """:func:`scaled` of every command ``prefix`` owns (:func:`_owned`)."""
    return [scaled(command) for command in _owned(prefix)]


def run_command(command: str, capture) -> str:
    """Run ``command`` (``helmetopt ...``, :func:`scaled`) with :func:`helmetopt.cli.main`;
    it must exit 0, print one JSON object under ``--json`` and hold its :data:`OUTPUT`
    text. ``capture`` is pytest's ``capfd`` or ``capsys``; returns the command's stdout."""
    from helmetopt.cli import main

    words = scaled(command)
    capture.readouterr()  # what ran before is not this command's output
    try:
        code = main(words)
    except SystemExit as done:
        code = done.code
    out, err = capture.readouterr()
    assert code == 0, f"{command}: exit {code}\n{err}"
    if "--json" in words:
        json.loads(out)  # exactly one JSON object
    for fragment, text in OUTPUT.items():
        if fragment in command:
            assert text in out, command
    return out


def run_commands(prefix: str, capture) -> list[str]:
    """Run every command ``prefix`` owns (:func:`_owned`); their stdouts, in the guide's order."""
    return [run_command(command, capture) for command in _owned(prefix)]
