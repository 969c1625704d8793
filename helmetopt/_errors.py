"""The error type of bad user input, importable without JAX (the CLI catches it)."""


class InputError(ValueError):
    """Bad user input; the message says what was given and what is allowed."""
