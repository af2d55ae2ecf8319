"""Stiffness model of SA-DEM (paper Sec. III, Eq. 1-2; Sec. V-A).

The fast models do not deform objects. The default makes a soft object's contacts with
the gripper and the panels compliant (``contact``, below); the paper's own account, the
``torque`` model, has a soft object *weaken the moment arm* of the force that the
gripper applies to it:

* Under a contact force ``F`` a soft object compresses by ``delta = |F| / k_s``
  (``k_s`` in N/m, the object's stiffness coefficient, drawn per episode).
* The compression happens along the moment arm ``r = c - g`` from the object's centre
  of mass ``g`` to the contact point ``c``: the force acts, in effect, at
  ``c' = c - delta * r / |r|``, so its torque about the centre of mass shrinks from
  ``r x F`` to ``(1 - delta / |r|) (r x F)``. This is Eq. 1 with the strain
  ``F cos(theta) / (A E)`` written as ``delta / |r|``: the torque that the gripper
  can transmit falls as the force grows, towards the upper bound of Eq. 2 where the
  arm would collapse; the strain is capped at ``MAX_STRAIN`` (foam densification).
* The translational push (the force itself) is unchanged, so a soft object is still
  pushed around the plane; only its rotation by the gripper is weaker.

Consequences, measured by the physics check (``sadem check-physics``):

* **Poke** tips an object over its far bottom edge with a horizontal push at height
  ``z``; quasi-statically it needs floor friction ``mu >= (w / 2) / z_eff`` where
  ``z_eff`` is the effective push height. Weakening the arm lowers ``z_eff`` below
  what friction allows, and the soft object slides instead of tipping (Eq. 2, d = h).
* **Flip**, in the paper, levers the object's long dimension (Eq. 2, d = l), so the same
  compression costs a small share of the arm and flipping still works on soft objects.
  The flip this world allows does not: see *Measured* below.

Rigid objects have ``k_s = inf`` and are unaffected. Under the soft model ``torque``
the correction is applied as a pure torque on the object body (``xfrc_applied``),
recomputed from the gripper-object contact forces at every control tick.

Soft models (``SceneConfig.soft_model``, one of :data:`SOFT_MODELS`):

* ``"contact"`` (default): compliant contacts. The object's contacts with the fingers
  and the panels become linear springs of ``k_s`` N/m each (:func:`contact_solref`), so
  the gripper's push compresses the object by ``|F| / k_s`` where it presses (a face
  contact of the finger has two contact points, a panel face four); the floor contact
  stays rigid and carries the weight without sinking. Under a poke the pressed top edge
  yields until the finger rides over it, the mechanism of Fig. 2(a).
* ``"torque"``: the torque correction above, on rigid geometry (the first world's
  model).
* ``"both"``: the two together.
* ``"flex"``: the reference, no stiffness model at all: a soft object is a deformable
  MuJoCo ``flexcomp`` box (:mod:`sadem.sim.flex`, single-box objects only) whose
  fingertip stiffness is ``k_s``, damped as a viscoelastic foam (Kelvin-Voigt,
  retardation time 0.01 s). It dents where it is pushed, softer at its edges than at
  its face centres, and sags under its weight; Euler at 0.5 ms (less for a stiff box).

Measured (``sadem check-physics --seeds 40 --soft-model M --k-range LO HI --bands 3
--chaos --json``, the same 40 seeds per cell, MuJoCo 4.0.1, ``docs/results.md``),
rigid poke / flip 1.00 / 0.90 under every model, soft poke / flip:

* ``contact``, 100-1000 N/m: 0.575 / 0.525 (100-215 N/m: 0.125 / 0.00; 215-464:
  0.92 / 0.83; 464-1000: 0.83 / 0.92); outcomes changed by a half-degree turn of every
  push: 3 % of episodes;
* ``torque``, 100-1000 N/m: 0.85 / 0.65, chaos 9 %; 40-160 N/m (the first world):
  0.625 / 0.375, chaos 18 %;
* ``contact``, 40-160 N/m: 0.05 / 0.03;
* ``flex``: 0.00 / 0.00 at 40-160 N/m and at 100-215 N/m, and 0.00 / 0.00 (20 seeds) at
  215-1000 N/m.

The reference agrees with compliant contacts below Eq. 5's ``k_low`` (200 N/m), where
neither strategy moves a soft box, and with neither fast model above it, where the fast
models poke and flip a soft box almost as a rigid one while the flex box is still
neither poked nor flipped: pushed near its top edge, the flex box dents there, the
contact normal tilts up and the slippery finger rides over the edge with about 3 N
where a rigid box takes 12 N and tips. Its coarse mesh (2 x 1 x 1 quadratic cells)
makes edges 0.3-0.7 times as stiff as the face centre it is calibrated on, so it errs
low there. No model makes the flip work on soft objects where the poke fails: this
world's flip (a tip toward a panel from one box height away, caught by the panel) turns
the box about the same edge with the same push as a poke, so softness weakens both
alike. ``contact`` is the default: it is the fast model the reference supports where
they can be compared within 0.15, and its outcomes are the least chaotic.

Constants (:class:`StiffnessRange`): soft ``k_s`` is drawn log-uniformly from
``[100, 1000] N/m``, a fingertip's stiffness on flexible foams (see the class).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RIGID_K = float("inf")

SOFT_MODELS = ("torque", "contact", "both", "flex")
"""How a soft object is soft in simulation: the torque correction, compliant contacts,
both, or a deformable flex body (see the module docstring)."""


@dataclass(frozen=True)
class StiffnessRange:
    """Range of the stiffness coefficient of soft objects, in N/m (log-uniform).

    The default [100, 1000] N/m is a fingertip's stiffness on soft foams: Sneddon's flat
    punch ``k = 2 a E / (1 - nu^2)`` with a 1 cm fingertip (``a`` = 5 mm) and ``nu`` =
    0.25 on Young's moduli of 10-100 kPa (flexible open-cell polyurethane foams at a
    few per cent relative density: Gibson and Ashby, *Cellular Solids*, 2nd ed., ch. 5)
    gives 107-1070 N/m. It spans Eq. 5's transition band (``DecideConfig.k_low`` 200 to
    ``k_high`` 1000 N/m) and its soft side; below 100 N/m the deformable reference
    (:mod:`sadem.sim.flex`) is neither poked nor flipped (``sadem check-physics
    --soft-model flex --k-range 40 160``: 0.00 / 0.00), so that range is not soft for
    this task but out of reach.
    """

    k_low: float = 100.0
    k_high: float = 1000.0

    def __post_init__(self) -> None:
        if not (0.0 < self.k_low <= self.k_high < np.inf):
            raise ValueError(
                f"stiffness range must satisfy 0 < k_low <= k_high < inf, got "
                f"({self.k_low}, {self.k_high})"
            )

    def sample(self, rng: np.random.Generator) -> float:
        return float(np.exp(rng.uniform(np.log(self.k_low), np.log(self.k_high))))


SOFTNESS_K_REF = 40.0
"""k_s (N/m) at which :func:`softness` is 0.5: the softest stiffness of the first world's
range, kept so that agents trained there read the same scale (0.04-0.29 over today's
[100, 1000] N/m)."""


def softness(k_s: float) -> float:
    """The stiffness as an observation: ``k_ref / (k_ref + k_s)`` with ``k_ref`` =
    :data:`SOFTNESS_K_REF`, in [0, 1) for any ``k_s > 0``: 0 for rigid objects
    (``k_s = inf``), 0.5 at 40 N/m, 0.2 at 160 N/m. It grows with the compliance
    ``1 / k_s``, on which the surviving torque depends (:func:`arm_factor`)."""
    if not k_s > 0.0:
        raise ValueError(f"stiffness coefficient must be > 0, got {k_s}")
    return 0.0 if np.isinf(k_s) else SOFTNESS_K_REF / (SOFTNESS_K_REF + k_s)


def compression(force_norm: np.ndarray | float, k_s: float) -> np.ndarray:
    """Compression ``delta = |F| / k_s`` of the object under a contact force, in metres.

    Args:
        force_norm: contact force magnitude(s) in N, any shape, >= 0.
        k_s: stiffness coefficient in N/m (``inf`` for rigid objects: no compression).
    """
    force_norm = np.asarray(force_norm, dtype=np.float64)
    if not k_s > 0.0:
        raise ValueError(f"stiffness coefficient must be > 0, got {k_s}")
    if np.isinf(k_s):
        return np.zeros_like(force_norm)
    return np.maximum(force_norm, 0.0) / k_s


MAX_STRAIN = 0.7
"""Largest compressive strain ``delta / |r|``: foams densify (stop compressing) at
strains of about 0.6-0.8, so a soft object always keeps ``1 - MAX_STRAIN`` of the torque."""


def arm_factor(
    arm_length: np.ndarray | float, delta: np.ndarray | float, max_strain: float = MAX_STRAIN
) -> np.ndarray:
    """Fraction ``1 - min(delta / |r|, max_strain)`` of the torque that survives compression."""
    arm_length = np.asarray(arm_length, dtype=np.float64)
    delta = np.asarray(delta, dtype=np.float64)
    safe = np.where(arm_length > 1e-9, arm_length, 1.0)
    strain = np.where(arm_length > 1e-9, delta / safe, 0.0)
    return 1.0 - np.clip(strain, 0.0, max_strain)


def torque_correction(
    contact_points: np.ndarray, forces: np.ndarray, com: np.ndarray, k_s: float
) -> np.ndarray:
    """Pure torque to add to a rigid-body simulation so that it behaves as the soft model.

    The gripper touches the object at ``K`` contact points (a face contact has several).
    The object compresses under their total force ``F = sum_j F_j``; the arm is the
    distance from the centre of mass to the force-weighted contact centroid. The
    torque ``tau = sum_j r_j x F_j`` that the contacts apply about the centre of mass
    is scaled by ``arm_factor(|r|, |F| / k_s)``, so the correction is
    ``-(1 - factor) * tau``.

    Args:
        contact_points: ``(K, 3)`` world contact points of the gripper on the object.
        forces: ``(K, 3)`` world forces that the gripper applies to the object, in N.
        com: ``(3,)`` the object's centre of mass.
        k_s: stiffness coefficient in N/m (``inf``: rigid, zero correction).

    Returns:
        ``(3,)`` world torque in N m.
    """
    contact_points = np.asarray(contact_points, dtype=np.float64).reshape(-1, 3)
    forces = np.asarray(forces, dtype=np.float64).reshape(-1, 3)
    if np.isinf(k_s) or len(forces) == 0:
        return np.zeros(3)
    # Called at every control tick with a handful of contacts: plain array arithmetic
    # (np.cross and np.linalg.norm cost more than the maths here).
    arms = contact_points - np.asarray(com, dtype=np.float64)
    weights = np.sqrt((forces * forces).sum(axis=1))
    total_weight = weights.sum()
    if total_weight <= 0.0:
        return np.zeros(3)
    total = forces.sum(axis=0)
    centroid_arm = (weights @ arms) / total_weight
    arm = float(np.sqrt(centroid_arm @ centroid_arm))
    delta = float(np.sqrt(total @ total)) / k_s
    strain = min(delta / arm, MAX_STRAIN) if arm > 1e-9 else 0.0
    ax, ay, az = arms[:, 0], arms[:, 1], arms[:, 2]
    fx, fy, fz = forces[:, 0], forces[:, 1], forces[:, 2]
    torque = np.array(
        [(ay * fz - az * fy).sum(), (az * fx - ax * fz).sum(), (ax * fy - ay * fx).sum()]
    )
    return -strain * torque


CONTACT_IMPEDANCE = 0.9
"""Impedance ``d`` of a soft object's compliant contacts, the same at every depth
(``solimp = (d, d, ...)``) so that the contact is a linear spring. 0.9 is MuJoCo's
default ``dmin``: the solver regularizes these contacts, friction included, as it does
every other one, and the spring itself comes from ``solref``. The static compression
does not depend on ``d``; the contact's natural frequency is ``sqrt(1 - d)`` times that
of a physical spring of ``k_s`` on the same mass."""


def contact_solref(
    k_s: float, inv_weight: float, impedance: float = CONTACT_IMPEDANCE
) -> tuple[float, float]:
    """MuJoCo's direct ``solref = (-k, -b)`` for a contact that compresses by ``|F| / k_s``
    under a quasi-static normal force ``F``.

    MuJoCo's direct stiffness and damping are not in N/m and N s/m: they set the
    reference acceleration ``a_ref = -b v - k r`` of the constraint, whose force is
    regularized by ``R = (1 - d) / d * A``, where ``A`` is the constraint's approximate
    inverse mass. A contact at rest under a normal force ``F`` therefore settles at the
    depth ``r`` where ``k r = (1 - d) A F``: a spring of ``k / ((1 - d) A)`` N/m. So
    ``k = k_s (1 - d) A``. With the impedance constant, the penetration obeys
    ``r'' = (1 - d) a_0 - b r' - k r``, critically damped for ``b = 2 sqrt(k)``: a pressed
    corner neither bounces nor creeps.

    Args:
        k_s: stiffness coefficient in N/m (finite, > 0).
        inv_weight: ``A`` in 1/kg, for a contact the sum of the two bodies'
            translational ``body_invweight0`` (> 0).
        impedance: ``d`` in (0, 1), the value :func:`contact_solimp` writes.

    Raises:
        ValueError: ``k_s`` infinite or <= 0, ``inv_weight`` <= 0, or ``impedance``
            outside (0, 1); the message names the value.
    """
    if not 0.0 < k_s < np.inf:
        raise ValueError(f"a compliant contact needs a finite stiffness k_s > 0, got {k_s}")
    if not inv_weight > 0.0:
        raise ValueError(f"inverse weight must be > 0 1/kg, got {inv_weight}")
    if not 0.0 < impedance < 1.0:
        raise ValueError(f"impedance must lie in (0, 1), got {impedance}")
    k = k_s * (1.0 - impedance) * inv_weight
    return -k, -2.0 * float(np.sqrt(k))


def contact_solimp(
    impedance: float = CONTACT_IMPEDANCE,
) -> tuple[float, float, float, float, float]:
    """``solimp`` with the depth-independent impedance ``d`` that :func:`contact_solref`
    assumes (``dmin = dmax``; width, midpoint and power are then unused).

    Raises:
        ValueError: ``impedance`` outside (0, 1).
    """
    if not 0.0 < impedance < 1.0:
        raise ValueError(f"impedance must lie in (0, 1), got {impedance}")
    return (impedance, impedance, 0.001, 0.5, 2.0)
