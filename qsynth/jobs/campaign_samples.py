"""The robots a campaign draws: the ranges and settings, the samples, and each sample's plant and R.

A sample (:class:`Sample`) is one robot: its pose (q2, q3), payload at the tool, friction scale
and plant delay, drawn uniformly in :class:`CampaignRanges` by :func:`draw_samples`. Its plant
(:func:`drawn_plant`) is joint 3 of that robot linearized at rest at its pose with its payload
and friction (:func:`qsynth.robot.batch.linearized_joint`: ``Kt / (J s² + B s + K)``, ``K`` the
gravity stiffness), behind its plant delay; its R (:func:`sample_deviation`) is
:func:`qsynth.models.plant_deviation.deviation` of that plant against the sampled factors of
the commissioned joint (400 µs, z⁻¹ ZOH, exact fractional delay).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import control as ct
import numpy as np

from qsynth.core.errors import CampaignError
from qsynth.jobs.experiments import HANGING, LIMIT_CYCLE_WINDOW, RobotSetup
from qsynth.models.plant_deviation import PerturbedPlant, deviation
from qsynth.robot.batch import linearized_joint
from qsynth.robot.params import paper_robot

__all__ = ["JOINT", "CampaignRanges", "CampaignSettings", "Sample", "corner_samples", "draw_samples", "drawn_plant",
           "sample_deviation"]


#: The joint whose Q the campaign tests (the paper's joint 3).
JOINT = 3


def _check_range(name: str, lo_hi, lo_min: float | None = None, hi_max: float | None = None,
                 hi_open: bool = False) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in lo_hi)
    except (TypeError, ValueError):
        raise CampaignError(f"{name} = {lo_hi!r} must be a pair (low, high) of numbers") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise CampaignError(f"{name} = {lo_hi!r} must be finite with low ≤ high")
    if lo_min is not None and lo < lo_min:
        raise CampaignError(f"{name} = {lo_hi!r} must not go below {lo_min:g}")
    if hi_max is not None and (hi >= hi_max if hi_open else hi > hi_max):
        raise CampaignError(f"{name} = {lo_hi!r} must stay {'below' if hi_open else 'at most'} {hi_max:g}")
    return lo, hi


@dataclass(frozen=True)
class CampaignRanges:
    """Ranges of the uniform draws (defaults printed by ``qsynth campaign``).

    q2 : rad, joint 2 (link 2) about hanging straight down (−π/2), ± 0.3 rad.
    q3 : rad, joint 3 relative to link 2, ± 1.2 rad: with q2 this keeps link 3 below the
        horizontal (|q2 + q3 + π/2| ≤ 1.5 rad < π/2), where gravity is a restoring stiffness.
    payload : kg at the tool (tip of link 3), 0–3 kg: the paper's violation case is a 3 kg tool.
    friction : scale of the viscous and Coulomb friction of every joint, 0.5–1.5 (bearing and
        drive losses drift with temperature and wear; neither is published).
    delay : s, plant delay on top of the sample of computation delay, 0–360 µs (< Ts = 400 µs:
        an amplifier's current loop and the encoder's read-out).
    """

    q2: tuple[float, float] = (-math.pi / 2 - 0.3, -math.pi / 2 + 0.3)
    q3: tuple[float, float] = (-1.2, 1.2)
    payload: tuple[float, float] = (0.0, 3.0)
    friction: tuple[float, float] = (0.5, 1.5)
    delay: tuple[float, float] = (0.0, 360e-6)

    def __post_init__(self):
        for name in ("q2", "q3"):
            object.__setattr__(self, name, _check_range(name, getattr(self, name)))
        object.__setattr__(self, "payload", _check_range("payload", self.payload, lo_min=0.0))
        object.__setattr__(self, "friction", _check_range("friction", self.friction, lo_min=0.0))
        object.__setattr__(self, "delay", _check_range("delay", self.delay, lo_min=0.0, hi_max=400e-6, hi_open=True))

    def describe(self) -> str:
        return (f"q2 {self.q2[0]:.4f}…{self.q2[1]:.4f} rad, q3 {self.q3[0]:.4f}…{self.q3[1]:.4f} rad, "
                f"payload {self.payload[0]:g}…{self.payload[1]:g} kg, friction ×{self.friction[0]:g}…{self.friction[1]:g}, "
                f"plant delay {self.delay[0] * 1e6:g}…{self.delay[1] * 1e6:g} µs (+ 1 sample of computation)")


@dataclass(frozen=True)
class CampaignSettings:
    """The two runs of every sample and how they are batched.

    Step disturbance of ``torque`` Nm on joint 3 and step command of ``amplitude`` rad on
    joint 3 (the paper's Fig. 9 and Fig. 8 sizes), both at ``t_step`` s, each simulated for
    ``t_step + window`` s; the metrics cover the ``window`` after the step. 1.5 s holds the
    designs' transients (the paper's Q settles within 2 % in about 1.5 s on the nominal robot,
    README), and the limit-cycle test looks at its last 0.5 s. ``chunk`` samples make one
    task (each sample's two runs are one call of the compiled graph, ``Function.map`` over 2).

    ``commissioned_payload`` [kg]: the tool the drives were commissioned with (their Kt, and so
    the per-unit plant every design uses, :attr:`RobotParams.calibration_payload`). 1.5 kg, the
    middle of the payload range: a sampled robot is up to 1.5 kg lighter or heavier than its
    nominal plant. (Heavier is the benign side for the observer; a lighter robot than the
    commissioned one is the paper's violation case, Fig. 10–13.)
    """

    torque: float = 0.5
    amplitude: float = 0.5
    t_step: float = 0.1
    window: float = 1.5
    chunk: int = 8
    commissioned_payload: float = 1.5

    def __post_init__(self):
        for name in ("torque", "amplitude", "t_step", "window"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and (v > 0 or (name == "t_step" and v >= 0))):
                raise CampaignError(f"{name} = {v!r} must be a positive finite number")
        if self.window < LIMIT_CYCLE_WINDOW:
            raise CampaignError(f"window = {self.window!r} s must be at least the limit-cycle window "
                                f"{LIMIT_CYCLE_WINDOW:g} s")
        if isinstance(self.chunk, bool) or int(self.chunk) != self.chunk or self.chunk < 1:
            raise CampaignError(f"chunk = {self.chunk!r} must be a positive integer")
        cp = self.commissioned_payload
        if not (isinstance(cp, (int, float)) and math.isfinite(cp) and cp >= 0):
            raise CampaignError(f"commissioned_payload = {cp!r} kg must be a non-negative finite mass")

    def setup(self) -> RobotSetup:
        """The robot (drives commissioned with :attr:`commissioned_payload`) at the hanging pose."""
        return RobotSetup(params=replace(paper_robot(), calibration_payload=float(self.commissioned_payload)))

    def nominal(self) -> "Sample":
        """The robot the first design is for: hanging pose, the commissioned payload, friction ×1,
        no plant delay (index −1)."""
        return Sample(-1, HANGING[1], HANGING[2], float(self.commissioned_payload), 1.0, 0.0)

    def n_samples(self, Ts: float) -> int:
        return int(round((self.t_step + self.window) / Ts))


@dataclass(frozen=True)
class Sample:
    """One robot: its pose, payload, friction scale and plant delay (``index`` in the draw)."""

    index: int
    q2: float
    q3: float
    payload: float
    friction: float
    delay: float

    @property
    def config(self) -> tuple[float, float, float]:
        return (0.0, self.q2, self.q3)


def corner_samples(ranges: CampaignRanges = CampaignRanges()) -> tuple[Sample, ...]:
    """The corners of the payload and q3 ranges at the largest plant delay (q2 at its middle,
    friction ×1), indices −2 … −5: the model set of a multi-model design (``models="corners"``)."""
    q2 = 0.5 * (ranges.q2[0] + ranges.q2[1])
    out = []
    for i, (m, q3) in enumerate((m, q3) for m in ranges.payload for q3 in ranges.q3):
        out.append(Sample(-2 - i, q2, q3, float(m), 1.0, float(ranges.delay[1])))
    return tuple(out)


def draw_samples(n: int, seed: int = 0, ranges: CampaignRanges = CampaignRanges()) -> tuple[Sample, ...]:
    """``n`` samples, uniform in ``ranges``: one ``(n, 5)`` draw of ``default_rng(seed)``,
    columns q2, q3, payload, friction, delay."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise CampaignError(f"n = {n!r} must be a positive integer number of samples")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise CampaignError(f"seed = {seed!r} must be a non-negative integer")
    u = np.random.default_rng(int(seed)).uniform(size=(int(n), 5))
    lo = np.array([r[0] for r in (ranges.q2, ranges.q3, ranges.payload, ranges.friction, ranges.delay)])
    hi = np.array([r[1] for r in (ranges.q2, ranges.q3, ranges.payload, ranges.friction, ranges.delay)])
    v = lo + u * (hi - lo)
    return tuple(Sample(i, *map(float, v[i])) for i in range(int(n)))


def drawn_plant(setup: RobotSetup, sample: Sample) -> PerturbedPlant:
    """Joint 3 of the sample's robot linearized at its pose, behind its plant delay."""
    kt, J, B, K = linearized_joint(setup.params, JOINT, sample.config, sample.payload, sample.friction)
    return PerturbedPlant(ct.tf([kt], [J, B, K]), sample.delay, f"sample {sample.index}")


def sample_deviation(setup: RobotSetup, sample: Sample) -> ct.StateSpace:
    """The sample's R in z against the commissioned joint's sampled factors (exact delay)."""
    return deviation(setup.sampled_factors(JOINT), drawn_plant(setup, sample))
