"""The ``flex`` soft model: a soft object as a MuJoCo deformable body (a reference).

Under ``SceneConfig(soft_model="flex")`` a soft episode's object is not a rigid body with
a stiffness model bolted on (:mod:`sadem.sim.stiffness`) but a deformable solid, a
MuJoCo ``flexcomp``, so that a poke or a flip meets a body that dents, bulges, sags and
springs back as continuum mechanics says. It is slow (see *Cost*): a reference to check
the fast models against, not a model to train on. Rigid objects (``k_s = inf``) stay the
rigid bodies of :class:`~sadem.sim.scene.Scene`, the same world as under every model.

Geometry. Only objects made of one box part (:data:`FLEX_OBJECTS`: the catalog's
``box``, ``book``, ``cereal_box``, ``tissue_box``) have a flex version; every other
object is refused by name (:func:`flex_extents`): a flex of an arbitrary convex mesh
needs a volume mesh of it (tetrahedra, e.g. from gmsh), which the package does not make.
The box is a grid of vertices at most ``VERTEX_SPACING`` apart (an odd count per axis,
so that every face has a vertex at its centre), inflated by the collision radius
``VERTEX_RADIUS`` to the box's exact size; its collision surface is the grid's outer
tetrahedra. The grid is chosen at the nominal size and scaled with the object, so the
three size scales of an episode draw are one mesh.

Degrees of freedom. ``dof="quadratic"``: the vertices follow a background grid of
``cellcount`` cells (about ``CELL_SIZE`` a side, at least one per axis: 2 x 1 x 1 for
the 16 x 7 x 9 cm box) with quadratic interpolation, 3 (2 c_x + 1)(2 c_y + 1)(2 c_z + 1)
dofs (135 for the box). ``trilinear`` (one cell, 24 dofs) bends nothing and lumps the
mass on the eight corners, which triples the box's moments of inertia; the quadratic
nodes carry Simpson weights (1/6, 4/6, 1/6 per axis), which give exactly a uniform
box's inertia. A free dof per vertex (``dof="full"``) went unstable within 40 ms.

Integration. MuJoCo 4.0.1 refuses flex elasticity under ``implicitfast``, the rigid
scene's integrator; the flex scene steps with ``Euler`` at ``FLEX_TIMESTEP`` (0.5 ms,
against the rigid scene's 2 ms), or shorter for a stiffer box (:func:`flex_timestep`:
0.5 ms up to 8 kPa, 0.05 ms at 80 kPa, about 1000 N/m). The push primitive scales its
substep counts by the ratio (:func:`sadem.sim.primitive.substep_scale`), so ticks, settle checks and
durations are the same in seconds.

Elasticity. Linear (corotated) elasticity with Young's modulus ``E`` and Poisson's ratio
``POISSON`` (0.25, open-cell foam). ``E`` is chosen per episode so that the box's
*fingertip stiffness* is the episode's ``k_s``: a fingertip pressing the centre of the
top face with ``|F|`` indents it by ``|F| / k_s``, as the other models and the tactile
probe (:mod:`sadem.sim.probing`) read ``k_s``. For a real foam block the relation would
be Sneddon's flat punch on a half-space, ``k = 2 a E / (1 - nu^2)`` (``a``: contact
radius, about 0.021 m x E for a 1 cm fingertip); the finite-element box is coarser than
a fingertip (a press spreads over a cell), so the relation is not derived but
*measured* (:meth:`FlexScene.fingertip_stiffness`): the box lies on its largest face at
the bin's centre, the scene's finger (the 1 cm capsule, its weld to the controller
released) is pushed down on the top face's centre with a known force
``CALIBRATION_FORCE`` (1 N, the middle of the probe's 0.5-1.5 N), and force over the
settled indentation is ``k``. Four presses, at ``CALIBRATION_YOUNG`` (3 to 50 kPa),
are joined by power laws ``k = c E^p``, and an episode's ``E`` solves them for ``k_s``.
For the box at scale 1.0 they measure 97, 209, 433 and 708 N/m (``k / E`` falls from
0.032 to 0.014 m: the stiffer box spreads a press less), so 100-1000 N/m is ``E`` =
3.1-95 kPa (extrapolated above 708 N/m); ``tests/sim/test_flex.py`` presses with the
finger on its controller instead and reads ``k_s`` within 10 % at 150 and 400 N/m.
The compiled model keeps one stiffness matrix per cell, linear in ``E``
(``mjModel.flex_stiffness``), so a reset scales it: no recompile per ``k_s``. The
calibration runs once per box size and process (about a second). Elsewhere on the box
the stiffness differs, as on a real block but more so on this coarse mesh: the centre
of a side face is about ``k_s``, the top face 2 cm from an end 0.3-0.7 ``k_s``, and a
horizontal push 8 mm below the top edge rides over the yielding edge.

Damping. Foam is viscoelastic: a Kelvin-Voigt solid with retardation time ``tau`` has
the loss tangent ``tan(delta) = omega tau``. MuJoCo's flex damping is
stiffness-proportional (Rayleigh, ``D = tau K``), which is that solid, so
:data:`FLEX_DAMPING` is ``tau``, 0.01 s. The box's lowest elastic mode, its bounce on
the floor, is at 5.6 Hz (``k_s`` = 40 N/m) to 11 Hz (160 N/m), measured undamped, where
0.01 s gives ``tan(delta)`` = 0.35-0.70: low-resilience (viscoelastic) foam and stuffed
objects, 0.3-1 (flexible polyurethane foam is 0.1-0.5). A released 2 N dent then
overshoots its rest height by 0-16 % of its depth, against 47-62 % undamped; 0.003 s
(``tan(delta)`` 0.1-0.2) still rang for over a second after a 2 cm drop. Without
damping a released squeeze springs back and can throw the box (an artefact: real foam
does not ring). Explicit damping limits the timestep: at 0.5 ms a 160 N/m box is stable
with ``tau`` = 0.02 s and diverges at 0.04 s, and with 0.01 s the box stays stable up to
about 400 N/m and diverges at 600 N/m; at 0.125 ms it is stable at 50 kPa and diverges
at 100 kPa. :func:`flex_timestep` keeps the product of timestep and modulus at half the
smallest that diverged (:data:`FLEX_STABILITY`).

Mass and size. The flexcomp gets the scaled object's mass on its nodes; the episode's
mass factor scales every node (:meth:`FlexScene.set_physics`), floor friction and the
size scale are drawn as for a rigid object, and the box's contacts have the rigid
object's friction and condim (the floor, the panels and the fingers take priority).
The calibration is at the nominal mass: the mass factor (0.8-1.2) changes the sag, not
``E``.

Pose and observation. The object's pose (:meth:`FlexScene.object_pose`) is the best
rigid fit of the vertices to their rest shape: the vertex centroid (the box's centre at
rest) and the Kabsch rotation (:func:`fit_pose`). Reward, success, targets and the
observation read it as they read a rigid body's pose. The observed cloud is the rest
surface samples moved by the fit pose, not the deformed surface: the env observes after
a step, when the object has settled and the gripper is gone, and the vertices then sit
0.6 mm (160 N/m) to 3 mm (40 N/m) RMS from the fitted rest shape
(:meth:`FlexScene.fit_residual`), the gravity sag: the softest box's top face sags 6 mm,
2 mm below where the cloud shows it (the fit pose sags 4 mm with it), against the 3 cm
success distance.

Cost: the scripted check's soft episodes run about 2 env steps/s, a random policy's
about 4, against about 190 for the rigid scene (``docs/results.md``, *The physics check*;
measured with two training processes on the two cores).

Not covered: the tactile probe (``sadem/Decide-v0``, :mod:`sadem.sim.probing`) models
its dents itself and is not meant for a flex scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sadem.core.geometry import axis_angle, kabsch, mat_to_quat, quat_to_mat
from sadem.sim.objects import CATALOG, ObjectSpec
from sadem.sim.scene import (
    OBJECT_CONDIM,
    OBJECT_FRICTION,
    OBJECT_RGBA,
    Scene,
    SceneConfig,
    build_spec,
    sample_layout,
)

FLEX_NAME = "object_flex"
FLEX_SCENE = SceneConfig(soft_model="flex")
"""The nominal scene under the flex soft model."""
FLEX_TIMESTEP = 0.0005
"""The longest timestep of a flex scene, s (Euler: explicit elasticity needs it short);
a stiffer box steps shorter (:func:`flex_timestep`)."""

FLEX_STABILITY = 4.0
"""Timestep times Young's modulus (s Pa) that a flex box may reach under Euler with
``FLEX_DAMPING``: measured on the box, 0.5 ms diverged at about 24 kPa (600 N/m) and
0.125 ms at 100 kPa (stable at 50 kPa), so ``dt E`` of 8-12 s Pa diverges; half the
smaller is kept."""

POISSON = 0.25
"""Poisson's ratio of open-cell foam (0.2-0.3 at small strain)."""

FLEX_DAMPING = 0.01
"""Rayleigh (Kelvin-Voigt) retardation time ``tau`` in s (module docstring, *Damping*)."""

CELL_SIZE = 0.08
"""Target edge of an interpolation cell, m."""

VERTEX_SPACING = 0.045
"""Largest spacing of the collision vertices, m."""

VERTEX_RADIUS = 0.001
"""Collision radius of the flex's elements, m (the grid is shrunk by it)."""

CALIBRATION_FORCE = 1.0
"""Fingertip force of the stiffness calibration, N."""

CALIBRATION_YOUNG = (3000.0, 7500.0, 20000.0, 50000.0)
"""Young's moduli (Pa) of the calibration presses: 98 to 708 N/m on the box at scale
1.0, log-spaced, since ``k(E)`` bends over this range (a power law through the two ends
read 11-20 % high in between); with the end segments' extrapolation they cover the
drawn 100-1000 N/m."""

CALIBRATION_SETTLE = 0.3
CALIBRATION_HOLD = 0.8
CALIBRATION_WINDOW = 0.1
"""Calibration timing, s: the box settles, the finger presses, the indentation is
averaged over the last window of the hold."""

FLEX_OBJECTS = tuple(
    name for name, spec in CATALOG.items() if len(spec.parts) == 1 and spec.parts[0].kind == "box"
)
"""Catalog objects with a flex version."""


def flex_extents(obj: ObjectSpec) -> np.ndarray:
    """Full extents ``(3,)`` in m of an object that has a flex version (one box part).

    Raises:
        ValueError: any other object; the message names it.
    """
    parts = obj.parts
    if len(parts) != 1 or parts[0].kind != "box" or np.abs(parts[0].pos).max() > 1e-9:
        kinds = "+".join(p.kind for p in parts)
        raise ValueError(
            f"soft model 'flex' has deformable versions of single-box objects only; "
            f"{obj.name!r} is made of {kinds} parts (flex objects: {', '.join(FLEX_OBJECTS)})"
        )
    return 2.0 * np.asarray(parts[0].size, dtype=np.float64)


@dataclass(frozen=True)
class FlexGrid:
    """The flexcomp's grid for a box of ``extents`` (m): vertex ``count`` and
    interpolation ``cells`` per axis."""

    extents: tuple[float, float, float]
    count: tuple[int, int, int]
    cells: tuple[int, int, int]

    def scaled(self, scale: float) -> FlexGrid:
        """The same discretization of the box scaled by ``scale``."""
        return FlexGrid(
            extents=tuple(e * scale for e in self.extents), count=self.count, cells=self.cells
        )

    @property
    def spacing(self) -> np.ndarray:
        """Vertex spacing ``(3,)``: the grid plus the collision radius is the box."""
        inner = np.asarray(self.extents) - 2.0 * VERTEX_RADIUS
        return inner / (np.asarray(self.count) - 1)


def flex_grid(extents: np.ndarray) -> FlexGrid:
    """Vertices at most ``VERTEX_SPACING`` apart, an odd number per axis (a vertex at every
    face centre); cells about ``CELL_SIZE`` a side, at least one per axis."""
    extents = np.asarray(extents, dtype=np.float64)
    count = 2 * np.ceil(extents / (2 * VERTEX_SPACING)).astype(int) + 1
    cells = np.maximum(1, np.round(extents / CELL_SIZE)).astype(int)
    return FlexGrid(
        extents=tuple(float(e) for e in extents),
        count=tuple(int(c) for c in count),
        cells=tuple(int(c) for c in cells),
    )


def flex_timestep(young: float, nominal: float = SceneConfig().timestep) -> float:
    """The flex scene's timestep (s) at Young's modulus ``young`` (Pa): ``nominal`` (the
    rigid scene's) over a whole number of substeps, at most :data:`FLEX_TIMESTEP` and
    at most :data:`FLEX_STABILITY` / ``young``, so that the push primitive's substep
    scale (:func:`sadem.sim.primitive.substep_scale`) stays exact."""
    n = max(round(nominal / FLEX_TIMESTEP), int(np.ceil(nominal * young / FLEX_STABILITY)))
    return nominal / n


def flexcomp_xml(grid: FlexGrid, mass: float, young: float, damping: float) -> str:
    """The ``<flexcomp>`` element of the box, centred at the world origin, unrotated."""

    def fmt(values) -> str:
        return " ".join(f"{float(v):.9g}" for v in values)

    return (
        f'<flexcomp name="{FLEX_NAME}" type="grid" dim="3" dof="quadratic" '
        f'count="{fmt(grid.count)}" cellcount="{fmt(grid.cells)}" '
        f'spacing="{fmt(grid.spacing)}" pos="0 0 0" mass="{mass:.9g}" '
        f'radius="{VERTEX_RADIUS:.9g}" rgba="{fmt(OBJECT_RGBA)}">'
        f'<contact condim="{OBJECT_CONDIM}" friction="{fmt(OBJECT_FRICTION)}" '
        f'selfcollide="none"/>'
        f'<edge equality="false"/>'
        f'<elasticity young="{young:.9g}" poisson="{POISSON:.9g}" damping="{damping:.9g}"/>'
        f"</flexcomp>"
    )


def fit_pose(vertices: np.ndarray, rest: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Best rigid fit of deformed ``vertices`` ``(V, 3)`` to their ``rest`` shape ``(V, 3)``
    (object frame, centroid at the origin): position ``(3,)`` (the vertex centroid) and
    quaternion ``(4,)`` (w, x, y, z) of the Kabsch rotation."""
    rot, trans = kabsch(np.asarray(rest, dtype=np.float64), np.asarray(vertices, dtype=np.float64))
    return trans, mat_to_quat(rot)


def lying_rotation(extents: np.ndarray) -> np.ndarray:
    """A rotation ``(3, 3)`` that lays the box on its largest face (thinnest axis up)."""
    up = int(np.argmin(extents))
    if up == 2:
        return np.eye(3)
    # x up: turn about y by -90 degrees; y up: about x by +90 degrees.
    return axis_angle(np.eye(3)[1 - up], np.pi / 2 * (1 if up == 1 else -1))


_CALIBRATIONS: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
"""Fingertip calibrations per box and scene settings: ``(young (2,), k (2,))``."""


class FlexScene(Scene):
    """The bin world with a soft box as a deformable flex body (module docstring).

    The object-facing methods of :class:`~sadem.sim.scene.Scene` read and write the
    flex's nodes instead of a free joint: the pose is the vertices' rigid fit, the
    mass is spread over the nodes, the compliance is Young's modulus. There is no
    ``object_body``: nothing of the rigid object exists here.

    ``grid`` (default: :func:`flex_grid` of ``obj``) fixes the discretization; the scene
    cache passes the nominal object's, scaled, so that every size scale of an object is
    the same mesh.

    Raises:
        ValueError: ``obj`` has no flex version (:func:`flex_extents`), ``grid`` is not
            of its size, or ``cfg`` is not the ``flex`` soft model.
    """

    def __init__(
        self,
        obj: ObjectSpec,
        cfg: SceneConfig = FLEX_SCENE,
        grid: FlexGrid | None = None,
    ):
        if not cfg.soft_flex:
            raise ValueError(
                f"a FlexScene needs SceneConfig(soft_model='flex'), got {cfg.soft_model!r}"
            )
        extents = flex_extents(obj)
        if grid is None:
            grid = flex_grid(extents)
        elif not np.allclose(grid.extents, extents, rtol=1e-9, atol=1e-12):
            raise ValueError(f"grid extents {grid.extents} are not {obj.name!r}'s {tuple(extents)}")
        self.grid = grid
        self.k_s = float("nan")
        super().__init__(obj, cfg)

    def _compile(self) -> mujoco.MjModel:
        spec = build_spec(self.obj, self.cfg, rigid_object=False)
        spec.option.timestep = FLEX_TIMESTEP
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
        self.reference_young = float(np.sqrt(np.prod(CALIBRATION_YOUNG)))
        flexcomp = flexcomp_xml(self.grid, self.obj.mass, self.reference_young, FLEX_DAMPING)
        xml = spec.to_xml()
        if xml.count("</worldbody>") != 1:
            raise RuntimeError("unexpected MJCF from MjSpec.to_xml(): no single </worldbody>")
        xml = xml.replace("</worldbody>", flexcomp + "</worldbody>")
        return mujoco.MjModel.from_xml_string(xml)

    def _bind_object(self) -> None:
        m, d = self.model, self.data
        f = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_FLEX, FLEX_NAME)
        self.flex_id = f
        nodes = m.flex_nodebodyid[m.flex_nodeadr[f] : m.flex_nodeadr[f] + m.flex_nodenum[f]]
        self.node_bodies = nodes.copy()
        # Each node has three world-axis slide joints, zero at its rest position.
        joints = m.body_jntadr[nodes][:, None] + np.arange(3)
        self._node_qpos = m.jnt_qposadr[joints]
        self._node_qvel = m.jnt_dofadr[joints]
        self.node_rest = m.body_pos[nodes].copy()
        self.nominal_node_mass = m.body_mass[nodes].copy()
        self.nominal_node_inertia = m.body_inertia[nodes].copy()
        self.nominal_mass = float(self.nominal_node_mass.sum())
        self._vertices = slice(m.flex_vertadr[f], m.flex_vertadr[f] + m.flex_vertnum[f])
        start = m.flex_stiffnessadr[f]
        end = m.flex_stiffnessadr[f + 1] if f + 1 < m.nflex else len(m.flex_stiffness)
        self._stiffness = slice(start, end)
        self._reference_stiffness = m.flex_stiffness[self._stiffness].copy()
        self.young = self.reference_young
        mujoco.mj_kinematics(m, d)
        mujoco.mj_flex(m, d)
        self.rest_vertices = d.flexvert_xpos[self._vertices].copy()
        self.reach = (
            float(np.linalg.norm(self.rest_vertices, axis=1).max())
            + VERTEX_RADIUS
            + self.cfg.finger_radius
            + 0.01
        )
        self._is_gripper_or_none = np.r_[self._is_gripper, False]  # index -1: no geom

    # -- physical properties -------------------------------------------------------

    @property
    def physics(self) -> tuple[float, float]:
        """The episode's ``(mass, floor_friction)``: the nodes' mass together."""
        m = self.model
        mass = float(m.body_mass[self.node_bodies].sum())
        return mass, float(m.geom_friction[self.floor_geom, 0])

    def set_physics(self, mass: float, floor_friction: float) -> None:
        """Object mass (spread over the nodes as compiled) and floor-object friction."""
        m = self.model
        ratio = mass / self.nominal_mass
        m.body_mass[self.node_bodies] = self.nominal_node_mass * ratio
        m.body_inertia[self.node_bodies] = self.nominal_node_inertia * ratio
        self.set_floor_friction(floor_friction)
        mujoco.mj_setConst(m, self.data)

    def set_young(self, young: float) -> None:
        """Young's modulus in Pa (scales the compiled per-cell stiffness matrices), and
        the timestep that keeps it stable (:func:`flex_timestep`)."""
        if not 0.0 < young < np.inf:
            raise ValueError(f"Young's modulus must be finite and > 0 Pa, got {young}")
        self.model.flex_stiffness[self._stiffness] = self._reference_stiffness * (
            young / self.reference_young
        )
        self.model.opt.timestep = flex_timestep(young, self.cfg.timestep)
        self.young = float(young)

    def set_compliance(self, k_s: float) -> None:
        """Make the box's fingertip stiffness ``k_s`` N/m (:meth:`young_for`).

        Raises:
            ValueError: ``k_s`` not finite and > 0 (a flex box is soft; rigid objects
                are rigid scenes).
        """
        if not 0.0 < k_s < np.inf:
            raise ValueError(f"a flex object is soft: k_s must be finite and > 0 N/m, got {k_s}")
        self.set_young(self.young_for(k_s))
        self.k_s = float(k_s)

    def young_for(self, k_s: float) -> float:
        """Young's modulus (Pa) whose fingertip stiffness is ``k_s`` N/m: the calibration
        presses joined by power laws ``k = c E^p`` (straight in log-log), the end ones
        extended beyond them."""
        young, k = self.calibration()
        lk, ly = np.log(k), np.log(young)
        i = int(np.clip(np.searchsorted(lk, np.log(k_s)) - 1, 0, len(lk) - 2))
        slope = (ly[i + 1] - ly[i]) / (lk[i + 1] - lk[i])
        return float(np.exp(ly[i] + slope * (np.log(k_s) - lk[i])))

    def calibration(self) -> tuple[np.ndarray, np.ndarray]:
        """Young's moduli ``(2,)`` and their measured fingertip stiffnesses ``(2,)``,
        measured once per box and scene settings in a process."""
        key = (self.grid, self.obj.mass, self.cfg, CALIBRATION_YOUNG, CALIBRATION_FORCE)
        if key not in _CALIBRATIONS:
            young = np.asarray(CALIBRATION_YOUNG, dtype=np.float64)
            k = np.array([self.fingertip_stiffness(e) for e in young])
            _CALIBRATIONS[key] = (young, k)
        return _CALIBRATIONS[key]

    def fingertip_stiffness(self, young: float, force: float = CALIBRATION_FORCE) -> float:
        """Measured fingertip stiffness (N/m) of the box at Young's modulus ``young``.

        The box lies on its largest face at the bin's centre (panels fixed) and settles;
        the finger, released from its controller, is set on the top face's centre and
        pushed down with ``force`` N; the stiffness is ``force`` over the indentation
        (the face's settled height minus the fingertip's, averaged over the hold's last
        ``CALIBRATION_WINDOW``). Leaves the scene reset (``mj_resetData``) with the
        previous modulus.
        """
        m, d = self.model, self.data
        previous = self.young
        self.set_layout(sample_layout(np.random.default_rng(0), "fixed", self.cfg))
        self.set_young(young)
        mujoco.mj_resetData(m, d)
        extents = np.asarray(self.grid.extents)
        rot = lying_rotation(extents)
        height = float(extents[np.argmin(extents)]) / 2
        self.set_object_pose(np.array([0.0, 0.0, height]), mat_to_quat(rot))
        self.park_gripper()
        mujoco.mj_forward(m, d)
        dt = m.opt.timestep
        mujoco.mj_step(m, d, int(round(CALIBRATION_SETTLE / dt)))
        up = self.rest_vertices @ rot.T
        top = int(np.argmin(np.linalg.norm(up[:, :2], axis=1) - 10.0 * up[:, 2]))
        surface = d.flexvert_xpos[self._vertices][top].copy()
        surface[2] += VERTEX_RADIUS
        radius = self.cfg.finger_radius
        self.set_controller_active(False)
        try:
            self.teleport_gripper(surface + np.array([0.0, 0.0, radius]))
            d.xfrc_applied[self.gripper_body, 2] = -force
            hold = int(round(CALIBRATION_HOLD / dt))
            window = int(round(CALIBRATION_WINDOW / dt))
            mujoco.mj_step(m, d, hold - window)
            heights = np.empty(window)
            for i in range(window):
                mujoco.mj_step(m, d)
                heights[i] = d.qpos[self.gripper_qpos][2] - radius
        finally:
            d.xfrc_applied[self.gripper_body] = 0.0
            self.set_controller_active(True)
            self.set_young(previous)
            mujoco.mj_resetData(m, d)
        indentation = float(surface[2] - heights.mean())
        if not indentation > 0.0:
            raise RuntimeError(
                f"flex calibration of {self.obj.name!r} at E = {young} Pa measured no "
                f"indentation ({indentation} m)"
            )
        return force / indentation

    # -- state -----------------------------------------------------------------------

    def vertices(self) -> np.ndarray:
        """World positions ``(V, 3)`` of the flex's vertices (after kinematics)."""
        return self.data.flexvert_xpos[self._vertices].copy()

    def set_object_pose(self, pos: np.ndarray, quat: np.ndarray) -> None:
        """The undeformed box at a pose, at rest."""
        d = self.data
        placed = self.node_rest @ quat_to_mat(quat).T + np.asarray(pos, dtype=np.float64)
        d.qpos[self._node_qpos] = placed - self.node_rest
        d.qvel[self._node_qvel] = 0.0

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The vertices' rigid fit: world position ``(3,)`` and quaternion ``(4,)``."""
        return fit_pose(self.data.flexvert_xpos[self._vertices], self.rest_vertices)

    def fit_residual(self) -> float:
        """RMS distance (m) of the vertices from the rest shape at the fit pose."""
        pos, quat = self.object_pose()
        fitted = self.rest_vertices @ quat_to_mat(quat).T + pos
        gap = self.data.flexvert_xpos[self._vertices] - fitted
        return float(np.sqrt((gap * gap).sum(axis=1).mean()))

    def object_speed(self) -> float:
        """As for a rigid body, the centre-of-mass speed plus 0.1 m times the angular
        speed, of the nodes' rigid motion (angular momentum over inertia)."""
        d = self.data
        mass = self.model.body_mass[self.node_bodies]
        total = mass.sum()
        vel = d.qvel[self._node_qvel]
        pos = d.xpos[self.node_bodies]
        centre = mass @ pos / total
        v_c = mass @ vel / total
        r = pos - centre
        momentum = (mass[:, None] * np.cross(r, vel - v_c)).sum(axis=0)
        inertia = (mass * (r * r).sum(axis=1)).sum() * np.eye(3) - (mass[:, None] * r).T @ r
        omega = np.linalg.solve(inertia, momentum)
        return float(np.linalg.norm(v_c) + 0.1 * np.linalg.norm(omega))

    # -- contacts ----------------------------------------------------------------------

    def _gripper_flex(self) -> tuple[np.ndarray, np.ndarray]:
        """Indices of the gripper-flex contacts and whether the flex is their side 2."""
        d = self.data
        n = d.ncon
        if n == 0:
            return np.zeros(0, dtype=int), np.zeros(0, dtype=bool)
        flex = d.contact.flex[:n]
        geom = d.contact.geom[:n]
        flex2 = flex[:, 1] == self.flex_id
        touch = (self._is_gripper_or_none[geom[:, 0]] & flex2) | (
            self._is_gripper_or_none[geom[:, 1]] & (flex[:, 0] == self.flex_id)
        )
        idx = np.flatnonzero(touch)
        return idx, flex2[idx]

    def gripper_contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """Contacts between gripper and box: points ``(K, 3)`` and the forces that the
        gripper applies to the box ``(K, 3)``, world frame."""
        m, d = self.model, self.data
        idx, flex2 = self._gripper_flex()
        if len(idx) == 0:
            return np.zeros((0, 3)), np.zeros((0, 3))
        local = np.zeros((len(idx), 6))
        for row, i in enumerate(idx):
            mujoco.mj_contactForce(m, d, int(i), local[row])
        frames = d.contact.frame[idx].reshape(-1, 3, 3)
        world = np.einsum("kji,kj->ki", frames, local[:, :3])
        sign = np.where(flex2, 1.0, -1.0)
        return d.contact.pos[idx].copy(), world * sign[:, None]

    def gripper_normal_force(self) -> float:
        """Normal force (N, >= 0) of the gripper on the box, summed over their contacts."""
        idx, _ = self._gripper_flex()
        if len(idx) == 0:
            return 0.0
        rows = self.data.contact.efc_address[idx]
        return float(self.data.efc_force[rows[rows >= 0]].sum())

    def gripper_penetration(self) -> float:
        """Deepest penetration (m, >= 0) of the gripper into anything, after mj_forward."""
        d = self.data
        n = d.ncon
        if n == 0:
            return 0.0
        mask = self._is_gripper_or_none[d.contact.geom[:n]].any(axis=1)
        if not mask.any():
            return 0.0
        return float(max(0.0, -d.contact.dist[:n][mask].min()))
