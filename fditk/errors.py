"""The exceptions and warnings of fditk: one base, :class:`FditkError`.

Errors about what the user gave (a file, a column, a parameter) also subclass
:class:`ValueError`; errors of the machine (no compiler, an FMU that cannot run
here) subclass :class:`RuntimeError`.  Each message names what was wrong and how
to fix it.  The command line turns a :class:`FditkError` into exit code 2 and
lets anything else surface as the bug it is.
"""
from __future__ import annotations

__all__ = ["FditkError", "LogFormatError", "RobotModelError", "EffectError", "ModelFileError",
           "BankError", "NotFittedError", "DetectionError", "DiagnosisError", "FMUError",
           "CodegenError",
           "ResidualInputError", "SimulationError", "OutputExistsError", "OutputWriteError",
           "NominalDataWarning", "FditkWarning", "JointLimitWarning"]


class FditkError(Exception):
    """Base of every error fditk raises on purpose.

    Parameters
    ----------
    *args
        The message (as for any exception).
    parameter : str or sequence of str, optional
        The parameters the message is about, each spelled ``name=value`` in it
        (``name=True`` for a switch, e.g. ``force=True``).

    Attributes
    ----------
    parameters : tuple of str
        Those names: the command line spells each as its flag (``--name value``,
        :meth:`spelled`), so it never guesses from the wording which words are parameters.
    """

    def __init__(self, *args, parameter=None):
        super().__init__(*args)
        self.parameters = ((parameter,) if isinstance(parameter, str)
                           else tuple(parameter or ()))

    @property
    def parameter(self) -> str | None:
        """The (first) parameter the message is about, or None."""
        return self.parameters[0] if self.parameters else None

    def spelled(self, flags: dict) -> str:
        """The message with each of :attr:`parameters` that ``flags`` (``{name: "--flag"}``)
        holds spelled as that flag: ``name=value`` -> ``--flag value``, ``name=True`` ->
        ``--flag``; the rest of the message as it is."""
        import re

        msg = str(self)
        for name in self.parameters:
            flag = flags.get(name)
            if flag:
                msg = re.sub(rf"(?<![\w.-]){re.escape(name)}=(True\b|[^\s,;:)]+)",
                             lambda m, f=flag: f if m.group(1) == "True" else f"{f} {m.group(1)}",
                             msg)
        return msg


class LogFormatError(FditkError, ValueError):
    """A log file that cannot be read as the fditk log format."""


class RobotModelError(FditkError, ValueError):
    """A robot name, URDF file or joint/link name that cannot be used."""


class EffectError(FditkError, ValueError):
    """An unknown effect, parameter or joint in an effect specification."""


class ModelFileError(FditkError, ValueError):
    """A model file that cannot be used (names the file, the entry and the fix)."""


class BankError(FditkError, ValueError):
    """Bad input to the observer bank (names the file, column or parameter)."""


class NotFittedError(BankError, AttributeError):
    """A fitted attribute (trailing underscore) or a method that needs one, asked of an
    estimator before ``fit`` (scikit-learn's ``NotFittedError``; an ``AttributeError``
    too, so ``hasattr`` and ``getattr(obj, name, default)`` work)."""


class DiagnosisError(FditkError, ValueError):
    """A log or option the diagnosis cannot use (a log that shows nothing, a validation log
    of other joints, an option out of range)."""


class DetectionError(FditkError, ValueError):
    """Bad input to fault detection (names the parameter and how to fix it)."""


class SimulationError(FditkError, ValueError):
    """A simulation or co-simulation that cannot run as asked: a time grid, step, controller
    or fault the plant, its integrator or the residual cannot take, or a run that diverges."""


class FMUError(FditkError, RuntimeError):
    """An FMU that cannot be built, read or run here (names the file and the problem)."""


class CodegenError(FditkError, RuntimeError):
    """The C code could not be generated or compiled."""


class ResidualInputError(FditkError, ValueError):
    """Input a residual generator cannot take: a log array with the wrong shape or a
    non-finite value, times not increasing, a gain the discrete recursion cannot take at
    the log's sampling, or values so large that the residual overflows."""


class OutputExistsError(FditkError, FileExistsError):
    """An output path that may not be written (it exists, or it is one of the inputs)."""


class OutputWriteError(FditkError, OSError):
    """An output that could not be written: the disk or quota is full, a file grew past a
    limit, the file system is read-only (nothing half-written is left)."""


class FditkWarning(UserWarning):
    """Base of fditk's warnings."""


class NominalDataWarning(FditkWarning):
    """The fault-free segment used for thresholds does not look fault-free."""


class JointLimitWarning(FditkWarning):
    """A log's positions lie beyond the robot's joint limits (the URDF's limits are often
    narrower than the hardware's; a swing-up or a continuous joint goes past them)."""
