"""Named exceptions for bad input.

Every error a user can cause with an argument or a file is a subclass of `PregraspInputError`.
The command line prints its message on one line and exits with code 2, without a traceback.
"""


class PregraspInputError(ValueError):
    """Bad input from the user: a file, a name, a number or a pose. The message names it and the fix."""


class UnknownObjectError(PregraspInputError):
    """An object name that is not in the library."""


class MeshError(PregraspInputError):
    """A mesh file that is missing, empty, corrupt, non-finite or of implausible size."""


class PoseError(PregraspInputError):
    """An object pose off the table or inside the robot."""


class RobotDescriptionError(PregraspInputError):
    """A robot description that names a missing file, body, site or joint."""


class OutputPathError(PregraspInputError):
    """An output path that cannot be written (missing folder, existing file without --force)."""


class TemplateError(PregraspInputError):
    """A template database file that is missing, malformed or inconsistent (names file, entry and field).

    `problems` lists every fault found, one line each; the message is the first (and the count).
    """

    def __init__(self, message: str, problems: tuple[str, ...] = ()):
        super().__init__(message)
        self.problems: tuple[str, ...] = problems or (message,)


class ClassifierModelError(PregraspInputError):
    """A classifier weight file that is missing, malformed or does not match the features."""


class PlanError(PregraspInputError):
    """A plan that cannot be executed: unknown joints, non-finite or jumping trajectories, bad phases."""
