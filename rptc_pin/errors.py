"""The error hierarchy of rptc-pin.

Every error a user can cause (a bad URDF, a bad config value, a diverging run) is an
:class:`RptcError`. The CLI turns it into a one-line message on stderr and a non-zero exit
code; it never shows a traceback for these.
"""

from __future__ import annotations


class RptcError(Exception):
    """Base class of every error rptc-pin raises on purpose."""


class RobotLoadError(RptcError):
    """A robot could not be loaded: missing/malformed URDF, non-physical inertia, bad joint."""


class ConfigError(RptcError):
    """A configuration key is unknown or a value breaks its rule (e.g. ``r must be > 1``)."""


class BoundsError(RptcError):
    """The bounds of M⁻¹ could not be computed (e.g. M(q) is singular somewhere)."""


class SimulationError(RptcError):
    """A simulation could not be set up (a diverging run is flagged in its log instead)."""


class EngineError(RptcError):
    """A second physics engine (MuJoCo) cannot be used: the optional package is not installed,
    it cannot compile the URDF, or the model it builds does not match Pinocchio's."""


class ResultError(RptcError):
    """A result directory or file is missing, incomplete, or would be overwritten."""


class FolderInUseError(ResultError):
    """A result folder is locked by another rptc-pin process."""


class DivergenceError(SimulationError):
    """Raised inside a run (e.g. exp(·) of eq. (23) overflows); the simulator catches it and
    flags the run ``diverged`` with ``t_fail`` and this reason instead of crashing."""


class RptcWarning(UserWarning):
    """Base class of rptc-pin's one-line notices: something was changed or assumed, and the
    user can run (the CLI prints ``rptc-pin: warning: <message>``)."""


class RobotLoadWarning(RptcWarning):
    """A robot loaded with a change or an assumption (an inertia repaired, a base fixed)."""


class DataError(RptcError):
    """A measured log cannot be used: a missing file, topic or joint column, too few samples, or
    data that cannot identify a model (e.g. a trajectory that excites nothing)."""
