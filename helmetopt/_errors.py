"""The error types the CLI catches, importable without JAX: bad user input, and an
optimisation stopped by Ctrl-C."""


class InputError(ValueError):
    """Bad user input; the message says what was given and what is allowed."""


class OptimizationInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped the optimisation after ``iteration`` completed iterations; the
    state was saved to ``checkpoint`` (None: the run had no checkpoint)."""

    def __init__(self, iteration: int, checkpoint=None):
        super().__init__(iteration, checkpoint)
        self.iteration = iteration
        self.checkpoint = checkpoint
