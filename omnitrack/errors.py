"""The omnitrack error hierarchy.

Domain code raises these; ``omnitrack.cli`` is the one place that turns them into a one-line message and an exit
code (DESIGN §5). No click here.

Exit codes: 0 success · 1 input data / artefact problem, or some sequences failed · 2 usage or config error ·
3 an ``evaluate --fail-under`` gate was not met.
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_DATA = 1
EXIT_USAGE = 2
EXIT_GATE = 3


class OmnitrackError(Exception):
    """Base class. ``exit_code`` says how the CLI ends when this escapes a stage."""

    exit_code = EXIT_DATA


class UsageError(OmnitrackError):
    """Wrong command-line use: a missing input path, conflicting options."""

    exit_code = EXIT_USAGE


class ConfigError(OmnitrackError):
    """An unknown config key, a wrong type or a value out of range."""

    exit_code = EXIT_USAGE


class InputDataError(OmnitrackError):
    """An input (video, image, annotation, checkerboard set) is unreadable, corrupt or unusable."""

    exit_code = EXIT_DATA


class ArtefactError(OmnitrackError):
    """An artefact on disk is malformed, of an unknown format/version, or inconsistent with another."""

    exit_code = EXIT_DATA


class MissingArtefactError(ArtefactError):
    """A stage needs an artefact that an earlier stage has not written yet."""

    exit_code = EXIT_USAGE


class GateError(OmnitrackError):
    """``evaluate --fail-under`` was not met."""

    exit_code = EXIT_GATE


class BatchError(OmnitrackError):
    """Some sequences of a batch failed; the others completed. ``failures`` maps sequence → one-line reason."""

    exit_code = EXIT_DATA

    def __init__(self, message: str, failures: dict[str, str] | None = None):
        super().__init__(message)
        self.failures = dict(failures or {})
