"""The error types the CLI catches, importable without JAX: bad user input, and an
optimisation stopped by Ctrl-C."""


class InputError(ValueError):
    """Bad user input; the message says what was given and what is allowed."""


class OptimizationInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped an optimisation in ``phase`` (one of :attr:`PHASES`) after
    ``iteration`` completed iterations (None: not known before the problem is built).
    The optimiser's state is in ``checkpoint`` (None: the run keeps none); ``result``
    is the design file once one is written (the phases after ``"writing"``)."""

    PHASES = ("setup", "optimising", "scoring", "writing", "written")
    """Building the problem (before the first iteration); iterating; scoring the
    designs after the last iteration; writing the result files; after the design file
    is written (plots, the report)."""

    def __init__(self, iteration: int | None, checkpoint=None, phase: str = "optimising", result=None):
        if phase not in self.PHASES:
            raise ValueError(f"unknown interrupted phase {phase!r}; choose one of: {', '.join(self.PHASES)}")
        super().__init__(iteration, checkpoint, phase, result)
        self.iteration = iteration
        self.checkpoint = checkpoint
        self.phase = phase
        self.result = result
