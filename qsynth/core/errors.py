"""Named errors of qsynth.

Every error subclasses a builtin so that callers can catch ``ValueError`` /
``RuntimeError`` without knowing qsynth, and carries a one-sentence message
that names the offending value.
"""

from __future__ import annotations

__all__ = [
    "QsynthError",
    "GainsError",
    "FactorizationError",
    "UnstableError",
    "ImproperError",
    "DataError",
    "DesignError",
    "SolverFailure",
    "ExportError",
    "UsageError",
    "RobotError",
    "ModelError",
    "SimulationError",
    "CampaignError",
    "CampaignFilesError",
    "EngineError",
    "WorkerLost",
]


class QsynthError(Exception):
    """Base class of all qsynth errors."""


class GainsError(QsynthError, ValueError):
    """The controller gains do not stabilize the plant (nominal or perturbed)."""


class FactorizationError(QsynthError, ValueError):
    """A coprime factorization is invalid: U not unimodular, a factor unstable, Bezout off."""


class UnstableError(QsynthError, ValueError):
    """A system that must lie in RH-infinity has a pole in the closed right half-plane."""


class ImproperError(QsynthError, ValueError):
    """A system that must be proper (or strictly proper) is not."""


class DataError(QsynthError, ValueError):
    """Frequency or time data is malformed: NaN, wrong shape, non-increasing frequency."""


class DesignError(QsynthError, ValueError):
    """A design specification is invalid or cannot be met (margin, cutoff, order)."""


class SolverFailure(QsynthError, RuntimeError):
    """A numerical backend (Clarabel, IPOPT) failed; the message carries its status."""


class ExportError(QsynthError, ValueError):
    """Code export impossible: bad name or directory, incompatible coefficients, or a design file
    that is malformed or whose certificate does not hold for its Q."""


class UsageError(QsynthError, ValueError):
    """Bad command-line input (an option's value, a missing file, conflicting options)."""


class RobotError(QsynthError, ValueError):
    """An argument of the simulated robot is invalid."""


class ModelError(RobotError):
    """An argument of the robot model is invalid (joint number, configuration, locking, a mass)."""


class SimulationError(RobotError):
    """An input of a closed-loop simulation is invalid (shape, NaN, Ts, joint, controller), or a run
    that must stay bounded did not."""


class CampaignError(QsynthError, ValueError):
    """A campaign's input is invalid (sample count, a range, a setting)."""


class CampaignFilesError(CampaignError):
    """An output folder's campaign files do not allow what was asked (reuse, resume)."""


class EngineError(QsynthError, RuntimeError):
    """An engine cannot be used (dask not installed, scheduler unreachable, bad worker count)."""


class WorkerLost(SolverFailure):
    """Workers died on the same tasks more often than the engine retries them."""
