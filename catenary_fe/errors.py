"""The project's one exception hierarchy.

Every error a user can cause derives from :class:`PcsimError`; the CLI turns it into one
clear line (or one line per problem) and a non-zero exit code, never a traceback.
"""

from __future__ import annotations


class PcsimError(Exception):
    """Root of all errors the tool reports to a user."""

    exit_code = 1


class InputError(PcsimError):
    """Bad input (scenario file, command-line value, FMU mapping).

    Carries every problem found, so that the user can fix them all at once.
    """

    exit_code = 2

    def __init__(self, problems: list[str] | str):
        if isinstance(problems, str):
            problems = [problems]
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


class ModelError(PcsimError):
    """The model cannot be built or solved (singular system, no convergence...)."""
