"""Every physical number of the simulated 3-DOF direct-drive arm, in one place.

The robot is the one of the paper's Table 1 (Shin et al., §5.2): joint 1 about the vertical
axis, joints 2 and 3 in a vertical plane that turns with joint 1, link lengths 40 / 22.5 /
24 cm, maximum torques 100 / 30 / 30 Nm, maximum speeds 1.2 / 2.4 / 2.4 rev/s, encoders of
1 024 000 / 655 360 / 655 360 pulses per revolution. These ratings (410 W and 250 W,
direct drive, ~10^6 pulse resolvers) match the Yokogawa Dynaserv DR-series motors of the
time: a 100 Nm / 1.2 rps unit for joint 1 and a 30 Nm / 2.4 rps unit for joints 2 and 3.

Not published, therefore chosen here (plausible for motors of these ratings and aluminium
links; NOT taken from a catalogue, which was not at hand): masses, inertias, Coulomb
friction. Each number carries its reasoning in a comment.

The drive scaling Kt [Nm per unit of the command u] and the viscous coefficient B are not
typed in: they are *defined* by the paper's identified per-unit plant
P = Kt / ((J s + B) s) with J/Kt = 0.0375 and B/Kt = 0.158 (qsynth.core.presets), evaluated at the
calibration configuration with the calibration payload. That is how a drive is commissioned
(its analog gain sets Nm per volt), and it makes the designs (which use the per-unit plant)
and the robot agree by construction at that configuration and drift apart physically
elsewhere (configuration-dependent inertia, payload). The calibration is computed from the
mass matrix M(q) in :func:`qsynth.robot.model.drive_constants`.

Conventions
-----------
Joint numbers are the paper's, 1..3; arrays index them 0..2. Angles [rad]:
q1 turns the arm plane about the vertical z axis; q2 is the elevation of link 2 above the
horizontal (positive up); q3 is the angle of link 3 relative to link 2 (same sense).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from qsynth.core.errors import ModelError

__all__ = [
    "Component",
    "JointParams",
    "RobotParams",
    "NOMINAL_CONFIG",
    "GRAVITY",
    "paper_robot",
]

#: Standard gravity [m/s²] (CGPM 1901 conventional value).
GRAVITY = 9.80665

#: Nominal (calibration) configuration [rad]: arm plane at q1 = 0, link 2 horizontal,
#: link 3 hanging straight down. Reasons: M22 depends on cos q3 only, and cos(−π/2) = 0 is
#: the midpoint of its range, so joint 2's nominal inertia is the centre of what it sees;
#: joint 3's gravity torque is zero there and its equilibrium is stable; M33 does not depend
#: on the configuration at all in this geometry.
NOMINAL_CONFIG: tuple[float, float, float] = (0.0, 0.0, -math.pi / 2)

_REV = 2.0 * math.pi  # rad per revolution


@dataclass(frozen=True)
class Component:
    """One rigid piece attached to a link frame.

    Parameters
    ----------
    name : str
        What it is (for reports).
    mass : float
        [kg].
    offset : tuple of 3 floats
        Centre of mass in the link frame [m]. Link frame: origin on the joint axis,
        x along the link, y along the joint axis (joints 2, 3), z completing the right hand.
        For link 1 (the column) z is vertical.
    inertia : tuple of 3 floats
        Principal moments (Ixx, Iyy, Izz) about the component's own centre of mass, in the
        link frame axes [kg m²].
    """

    name: str
    mass: float
    offset: tuple[float, float, float]
    inertia: tuple[float, float, float]


def _rod(name: str, mass: float, length: float, start: float = 0.0) -> Component:
    """A slender uniform rod along x from ``start`` to ``start + length``.

    I_yy = I_zz = m L²/12 about its centre; I_xx taken as 1 % of that (a hollow beam of
    ~4 cm section is thin compared with its length). Written by hand because it is the
    textbook formula, not an algorithm.
    """
    i_t = mass * length**2 / 12.0
    return Component(name, mass, (start + length / 2.0, 0.0, 0.0), (0.01 * i_t, i_t, i_t))


def _disc(name: str, mass: float, axial: float, x: float = 0.0) -> Component:
    """A motor part (rotor or stator): axial inertia about y, half of it about x and z
    (thin-disc ratio I_radial = I_axial/2)."""
    return Component(name, mass, (x, 0.0, 0.0), (axial / 2.0, axial, axial / 2.0))


@dataclass(frozen=True)
class JointParams:
    """Ratings and friction of one joint (paper Table 1 plus chosen friction).

    Parameters
    ----------
    length : float
        Link length [m] (Table 1).
    tau_max : float
        Maximum motor torque [Nm] (Table 1); the saturation of ``Kt·u``.
    speed_max : float
        Maximum speed [rad/s] (Table 1, rev/s × 2π).
    encoder_pulses : int
        Pulses per revolution (Table 1); quantum Δ = 2π / pulses.
    j_over_kt : float
        Per-unit inertia J/Kt of the identified nominal plant [unit·s²/rad]; defines Kt.
    b_over_kt : float
        Per-unit viscous damping B/Kt [unit·s/rad]; defines B = b_over_kt · Kt.
    coulomb : float
        Coulomb friction torque [Nm], smoothed as ``coulomb·tanh(q̇/v_eps)``.
    """

    length: float
    tau_max: float
    speed_max: float
    encoder_pulses: int
    j_over_kt: float
    b_over_kt: float
    coulomb: float

    @property
    def quantum(self) -> float:
        """Encoder resolution Δ = 2π / pulses [rad]."""
        return _REV / self.encoder_pulses


@dataclass(frozen=True)
class RobotParams:
    """The whole arm: joints, the rigid components of each link, payload, calibration.

    Kt and B are derived, not stored: see :func:`qsynth.robot.model.drive_constants`.
    """

    joints: tuple[JointParams, JointParams, JointParams]
    #: Components of link 1 (turns with q1 about z), link 2 and link 3 (frames above).
    link1: tuple[Component, ...]
    link2: tuple[Component, ...]
    link3: tuple[Component, ...]
    #: Height of the joint-2 axis above the base [m]: link 1 (the column) is 40 cm (Table 1).
    shoulder_height: float
    #: Point payload at the tip of link 3 [kg]. 0 by default; an experiment raises it to
    #: change the inertia physically (Kt stays as calibrated with ``calibration_payload``).
    payload_mass: float = 0.0
    #: Payload used when the drives were calibrated [kg].
    calibration_payload: float = 0.0
    #: Configuration at which the drives were calibrated [rad] (see NOMINAL_CONFIG).
    calibration_config: tuple[float, float, float] = NOMINAL_CONFIG
    #: Smoothing speed of the Coulomb friction tanh(q̇/v_eps) [rad/s]. 0.1 rad/s is 0.7 % of
    #: joint 3's maximum speed; friction is at full value (tanh ≥ 0.995) above 0.3 rad/s and
    #: acts as a steep viscous slope coulomb/v_eps (3 Nm·s/rad on joints 2, 3) near rest; a
    #: true stick phase is not modelled. Why not smaller: a reversal passes |q̇| < v_eps in
    #: 2 v_eps / q̈ ≥ 0.2 ms even at joint 3's largest acceleration (30 Nm / 0.033 kg m²),
    #: which the fixed-step RK4 resolves. Measured on a saturating PID step (1 s): RK4 vs
    #: solve_ivp differ by 2.8e-7 rad at v_eps = 0.1 but 2.3e-5 rad at v_eps = 0.01 (1 step
    #: per 400 µs), and by ~1e-13 rad with Coulomb friction off.
    v_eps: float = 0.1
    #: Gravity [m/s²], along −z.
    gravity: float = GRAVITY

    def __post_init__(self):
        for name in ("payload_mass", "calibration_payload"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ModelError(f"{name} = {v!r} must be a finite non-negative mass in kg")
        if not (math.isfinite(self.v_eps) and self.v_eps > 0.0):
            raise ModelError(f"v_eps = {self.v_eps!r} must be a positive speed in rad/s")
        if len(self.calibration_config) != 3:
            raise ModelError(
                f"calibration_config = {self.calibration_config!r} must have three angles"
            )

    def with_payload(self, mass: float) -> "RobotParams":
        """The same robot (same drives, same Kt) carrying ``mass`` kg at the tip."""
        return replace(self, payload_mass=float(mass))

    @property
    def tau_max(self) -> tuple[float, float, float]:
        return tuple(j.tau_max for j in self.joints)

    @property
    def speed_max(self) -> tuple[float, float, float]:
        return tuple(j.speed_max for j in self.joints)

    @property
    def quantum(self) -> tuple[float, float, float]:
        return tuple(j.quantum for j in self.joints)

    @property
    def coulomb(self) -> tuple[float, float, float]:
        return tuple(j.coulomb for j in self.joints)


# --- the paper's robot -----------------------------------------------------------------

#: Paper's per-unit nominal plant (see qsynth.core.presets), pinned by the two published Q's.
_J_OVER_KT = 0.0375
_B_OVER_KT = 0.158

# Motor parts. A 30 Nm / 250 W direct-drive motor of the DR class weighs ~5 kg: rotor
# (magnet ring + hub) 1.2 kg with axial inertia 0.010 kg m² (a 1.2 kg ring of ~13 cm
# diameter: m r² ≈ 1.2·0.065² ≈ 0.005, doubled for hub, bearing inner race and encoder
# disc), stator + housing + resolver 4.0 kg. The 100 Nm / 410 W joint-1 motor is larger:
# rotor inertia 0.080 kg m² (≈ 8× the small one: torque scales with rotor volume, inertia
# with volume × r²).
_ROTOR_30NM_MASS, _ROTOR_30NM_J = 1.2, 0.010
_STATOR_30NM_MASS, _STATOR_30NM_J = 4.0, 0.015  # stator axial inertia ~ its m r², r ≈ 6 cm
_ROTOR_100NM_J = 0.080


def _paper_joints() -> tuple[JointParams, JointParams, JointParams]:
    """Ratings (Table 1) and chosen friction of the three joints."""
    j1 = JointParams(
        length=0.40,  # Table 1: column height 40 cm
        tau_max=100.0,  # Table 1
        speed_max=1.2 * _REV,  # Table 1: 1.2 rev/s
        encoder_pulses=1_024_000,  # Table 1
        # Joint 1 is not in the paper's experiments; its drive is scaled like the others
        # (same per-unit plant at the nominal configuration) so that any controller designed
        # with the per-unit plant also fits it there.
        j_over_kt=_J_OVER_KT,
        b_over_kt=_B_OVER_KT,
        coulomb=1.5,  # 1.5 % of the 100 Nm rating: bearing + seal drag of a large DD motor
    )
    j23 = dict(
        tau_max=30.0,  # Table 1
        speed_max=2.4 * _REV,  # Table 1: 2.4 rev/s
        encoder_pulses=655_360,  # Table 1
        j_over_kt=_J_OVER_KT,  # paper's identified plant (qsynth.core.presets)
        b_over_kt=_B_OVER_KT,  # idem. B = 0.158 Kt is large for bearings alone: it stands
        # for bearing drag plus the drive's electrical damping (back-EMF through the
        # amplifier), which the paper's identification lumps together.
        # Coulomb friction 0.1 Nm (0.3 % of the 30 Nm rating: bearing drag only, no gearing).
        # Not published. Bounded by the paper: its PID holds joint 3 with a loop stiffness
        # Kt·Kp ≈ 0.9 Nm/rad (per-unit Kp = 0.632), so friction f leaves a dead band of
        # f / 0.9 rad; Fig. 8 shows the PID tracking like the 2-DOF loop, which rules out
        # the 0.3 rad a 0.3 Nm (1 %) friction would give.
        coulomb=0.1,
    )
    j2 = JointParams(length=0.225, **j23)  # Table 1: 22.5 cm
    j3 = JointParams(length=0.24, **j23)  # Table 1: 24 cm
    return j1, j2, j3


def _paper_links(j2: JointParams, j3: JointParams) -> tuple[tuple[Component, ...], ...]:
    """The rigid components of links 1, 2 and 3 (masses chosen, module docstring)."""
    link1 = (
        # Rotor of motor 1, turning with q1 about the vertical axis (its axis is z here,
        # so its axial inertia goes in Izz).
        Component("rotor 1", 3.0, (0.0, 0.0, 0.05), (0.04, 0.04, _ROTOR_100NM_J)),
        # Column: aluminium tube, 6 kg, radius ~6 cm: Izz = m r² ≈ 0.02 (thin wall).
        Component("column", 6.0, (0.0, 0.0, 0.20), (0.09, 0.09, 0.02)),
        # Stator of motor 2 on top of the column, its axis horizontal (y): about the
        # vertical axis it turns like a disc about a diameter.
        Component(
            "stator 2",
            _STATOR_30NM_MASS,
            (0.0, 0.0, 0.40),
            (_STATOR_30NM_J / 2, _STATOR_30NM_J, _STATOR_30NM_J / 2),
        ),
    )
    link2 = (
        _disc("rotor 2", _ROTOR_30NM_MASS, _ROTOR_30NM_J),  # on the shoulder axis
        _rod("link 2 beam", 2.0, j2.length),  # aluminium box beam, 2 kg over 22.5 cm
        # Motor 3 sits at the elbow: its stator and housing belong to link 2.
        _disc("stator 3", _STATOR_30NM_MASS, _STATOR_30NM_J, x=j2.length),
        # Counterweight behind the shoulder (steel, 14 kg at 13 cm): with link 3 balanced
        # about the elbow, link 2's own moment is Σ m x = 2·0.1125 + (4 + 3.2)·0.225
        # = 1.85 kg m, so 14 × 0.13 = 1.82 kg m leaves ≈ 0.2 Nm of gravity on joint 2 for
        # any q3. Vertical-plane direct-drive arms are balanced like this because the
        # drives' soft PID loops (the paper's Kp = 0.632 per unit) could not hold an
        # unbalanced arm: unbalanced, gravity on joint 2 would be 18 Nm, 1.5 per unit.
        _disc("counterweight 2", 14.0, 0.02, x=-0.13),  # 1.82 kg m
    )
    link3 = (
        _disc("rotor 3", _ROTOR_30NM_MASS, _ROTOR_30NM_J),  # on the elbow axis
        _rod("link 3 beam", 1.2, j3.length),  # lighter beam + tool flange, 1.2 kg
        # Counterweight behind the elbow, 0.8 kg at 15 cm: it balances 0.12 of the beam's
        # 0.144 kg m, leaving 0.024 kg m (0.24 Nm at horizontal, i.e. a gravity stiffness of
        # 0.24 Nm/rad about the hanging pose): gravity stays a disturbance the DOB must
        # reject, at about a quarter of the PID's stiffness Kt·Kp = 0.88 Nm/rad.
        _disc("counterweight 3", 0.8, 0.001, x=-0.15),
    )
    return link1, link2, link3


def paper_robot(payload_mass: float = 0.0) -> RobotParams:
    """The Table-1 arm with the chosen masses (module docstring) and ``payload_mass`` kg.

    The drives are calibrated with no payload at :data:`NOMINAL_CONFIG`; a payload makes the
    robot heavier than the design plant, as a real payload would.
    """
    j1, j2, j3 = _paper_joints()
    link1, link2, link3 = _paper_links(j2, j3)
    return RobotParams(
        joints=(j1, j2, j3),
        link1=link1,
        link2=link2,
        link3=link3,
        shoulder_height=j1.length,
        payload_mass=float(payload_mass),
    )
