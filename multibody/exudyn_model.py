"""The biped as an Exudyn multibody system: an independent second formulation of :class:`multibody.Biped`.

The analytic model (:mod:`multibody.chain`) writes the Lagrange equations in
absolute angles. :class:`ExudynBiped` builds the same robot a second time, in Exudyn,
as an ``ObjectKinematicTree`` in *relative* joint coordinates, and asks
Exudyn's solver for its mass matrix and its force terms. Nothing here calls
the analytic dynamics (only annex D's clamp of R2x, :func:`multibody.support_dynamics.optimal_r2x`,
a pure function, is shared); the two meet in the tests (``tests/test_exudyn_model.py``; one phase in
``tests/test_exudyn_phase.py``, walks in ``tests/test_exudyn_walk.py``, rear contacts in
``tests/test_exudyn_rear_contact.py``) and in the hybrid simulation, which evaluates both impact maps
(:mod:`multibody.exudyn_simulation`).

Every number comes from one :class:`~multibody.BipedParameters` (default
:data:`multibody.HYDROID`); springs are the same :class:`multibody.Springs` as
in the analytic model.

The model is spread over these modules:

* :mod:`multibody.exudyn_tree`: the three kinematic trees (single support, double support, floating), the
  coordinate maps z = S q and θ = P z, and the Exudyn conventions used;
* this module: :class:`ExudynBiped`, the Exudyn systems of one contact situation and the queries on them
  (mass matrix, force terms, kinematics, energy, and through the modules below inverse dynamics and impacts);
* :mod:`multibody.exudyn_forces`: inverse dynamics, the joint torques and contact reactions of a motion
  (:class:`ContactForces`);
* :mod:`multibody.exudyn_solver`: :class:`SolverSettings`;
* :mod:`multibody.exudyn_phase`: one contact phase integrated by Exudyn's solver (:class:`PhaseOptions`,
  :class:`PhaseRecord`), with :mod:`multibody.exudyn_events` for what ends it and where;
* :mod:`multibody.exudyn_impact`: Exudyn's impact map.

Simulation
----------
:meth:`ExudynBiped.simulate` integrates one contact phase (used phase by phase by
:func:`multibody.exudyn_simulation.simulate_walk`), with one of two methods (:class:`SolverSettings`):

* ``"trapezoidal"`` (default): Exudyn's implicit generalized-α (index 3) with spectral radius 1, the
  trapezoidal Newmark rule, on the held tree with its constraints; reactions are the constraint
  multipliers. Every support, the knee lock, the closed loop of double support.
* ``"rk44"``: single support without knee lock only. Exudyn's explicit RK44 on a second system, the
  6-coordinate chain rooted at the fixed stance ankle (links z3..z8 of the single-support tree, base (0, h_p));
  fourth order. The stance reaction of each sample is then the held tree's M S q̈ − f on the root rows (Exudyn's
  own quantities, the multipliers those constraints would carry), not a solver multiplier. Exudyn's explicit
  solvers ignore constraints, and their elimination of coordinate constraints
  (``timeIntegration.explicit.eliminateConstraints``) gives wrong dynamics for the held tree (5 % energy drift
  in 0.3 s): hence the separate rooted chain.

A new initial state takes effect only through the node's ``initialCoordinates`` plus ``Assemble()``; the
phase run does both at every (re)start (:mod:`multibody.exudyn_phase`, with Exudyn's other pitfalls).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import exudyn as exu
import numpy as np
from exudyn.itemInterface import (
    CoordinateConstraint,
    LoadForceVector,
    MarkerBodyPosition,
    MarkerKinematicTreeRigid,
    MarkerNodeCoordinate,
    NodePointGround,
    ObjectGround,
    SphericalJoint,
)

from ._checks import as_samples, choice, same_length
from .exudyn_events import (
    CONTACT_TOLERANCE,
    EVENT_ARM_HEIGHT,
    EVENT_HEIGHT_TOLERANCE,
    EVENT_MAX_ITERATIONS,
    EVENT_MIN_STEP,
    LATCH_LOCATION_TOLERANCE,
    LATCH_TOLERANCE,
    MAX_TANGENTIAL_TOUCHDOWN,
    STICK_VELOCITY_TOLERANCE,
)
from .exudyn_forces import ContactForces, checked_r2x, forces_from_residual
from .exudyn_impact import impact_rows, solve_impact
from .exudyn_phase import PhaseOptions, PhaseRecord, TorqueLaw, _PhaseRun, check_phase
from .exudyn_solver import SolverSettings, simulation_settings
from .exudyn_tree import (
    COORDINATES,
    POINTS,
    SUPPORTS,
    THETA,
    ExudynSystem,
    create_tree,
    linear_map,
    spring_control,
    tree_layout,
)
from .impacts import IMPACT_KINDS, SLIDING_KINDS
from .kinematics import GENERAL_COORDINATES
from .parameters import HYDROID, BipedParameters
from .springs import Springs

__all__ = [
    "CONTACT_TOLERANCE",
    "COORDINATES",
    "EVENT_ARM_HEIGHT",
    "EVENT_HEIGHT_TOLERANCE",
    "EVENT_MAX_ITERATIONS",
    "EVENT_MIN_STEP",
    "LATCH_LOCATION_TOLERANCE",
    "LATCH_TOLERANCE",
    "MAX_TANGENTIAL_TOUCHDOWN",
    "POINTS",
    "STICK_VELOCITY_TOLERANCE",
    "SUPPORTS",
    "THETA",
    "ContactForces",
    "ExudynBiped",
    "PhaseOptions",
    "PhaseRecord",
    "SolverSettings",
    "TorqueLaw",
]


def _check_model_options(support: str, rear_toe: bool, toe_slide: bool, rear_heel: bool) -> None:
    if rear_toe and support != "single":
        raise ValueError("rear_toe: the rear-toe contact belongs to the single-support model")
    if rear_heel and (support != "single" or rear_toe):
        raise ValueError("rear_heel: the rear-heel contact belongs to the single-support model, without rear_toe")
    if toe_slide and not (rear_toe or rear_heel):
        raise ValueError("toe_slide: only the rear-toe and rear-heel models have a point that slides")


def _check_model_inputs(params: object, springs: object, settings: object) -> None:
    if not isinstance(params, BipedParameters):
        raise ValueError(f"params must be a BipedParameters, got {type(params).__name__}")
    if springs is not None and not isinstance(springs, Springs):
        raise ValueError(f"springs must be a multibody.Springs or None, got {type(springs).__name__}")
    if not isinstance(settings, SolverSettings):
        raise ValueError(f"settings must be a SolverSettings or None, got {type(settings).__name__}")


class ExudynBiped:
    """The HYDROID biped built in Exudyn for one contact situation.

    Args:
        support: ``"single"`` (stance foot 1 flat, coordinates ``q_ss`` (6)), ``"double"`` (heel 1 pivot,
            toe 2 held, ``q_ds`` (7)) or ``"floating"`` (no contact, general coordinates (9)).
        params: the robot (default :data:`multibody.HYDROID`).
        springs: parallel springs (3.21), realised as Exudyn joint P-control; None for none.
        settings: solver settings for :meth:`simulate`.
        rear_toe: single support only: the rear-toe model, with toe 2 held on the ground as well (the rear-toe
            contact of :mod:`multibody.exudyn_simulation`; a phase ends where the toe's reaction lets go,
            :meth:`simulate`). A separate model, so that the plain single support carries no toe joint.
        toe_slide: with ``rear_toe`` (``rear_heel``): the sliding rear-toe (rear-heel) model. The point is held on
            the ground in y only, and a horizontal Coulomb friction force acts on it (:meth:`simulate`,
            ``toe_friction``).
        rear_heel: single support only: the rear-heel model, its mirror, with heel 2 held on the ground (a leaving
            foot that tipped back onto its heel); not with ``rear_toe``.

    Attributes:
        support, params, springs, settings, rear_toe, toe_slide, rear_heel: as given.
        held_point: the point of foot 2 a ground joint holds: ``"toe2"`` (double support, the rear-toe
            models), ``"heel2"`` (the rear-heel model), None (plain single support, floating).
        rear_contact: one of the single-support models that hold a point of foot 2.
        coordinates: names of the multibody coordinates ``q``.
        S: ``(9, k)`` tree coordinates from multibody coordinates, z = S q.
        P: ``(6, 9)`` relative joint angles (3.28) from tree coordinates, θ = P z.
        mbs: the Exudyn ``MainSystem`` of the held tree; tree, node: its ``ObjectKinematicTree`` and node.

    Dynamics from Exudyn (all vectorised over samples, ``(n, k)`` or ``(k,)``): :meth:`mass_matrix`,
    :meth:`bias_forces` (C q̇ + G), :meth:`generalized_forces`, :meth:`inverse_dynamics` (Γ),
    :meth:`contact_forces` (Γ, reactions, ZMP), :meth:`energy`, :meth:`impact` (floating model);
    kinematics: :meth:`point_positions`, :meth:`point_velocities`, :meth:`point_jacobian`,
    :meth:`general_state`; simulation of one phase: :meth:`simulate`, with :meth:`reactions` to turn its
    multipliers into forces.
    """

    def __init__(
        self,
        support: str = "single",
        params: BipedParameters = HYDROID,
        springs: Springs | None = None,
        settings: SolverSettings | None = None,
        rear_toe: bool = False,
        toe_slide: bool = False,
        rear_heel: bool = False,
    ) -> None:
        self.support = choice("support", support, SUPPORTS)
        _check_model_options(self.support, rear_toe, toe_slide, rear_heel)
        self.rear_toe = bool(rear_toe)
        self.rear_heel = bool(rear_heel)
        self.rear_contact = self.rear_toe or self.rear_heel
        self.held_point: str | None = (
            "toe2" if (self.support == "double" or self.rear_toe) else "heel2" if self.rear_heel else None
        )
        self.toe_slide = bool(toe_slide)
        if settings is None:
            settings = SolverSettings()
        _check_model_inputs(params, springs, settings)
        self.params, self.springs, self.settings = params, springs, settings
        self.coordinates = COORDINATES[self.support]
        self._layout = tree_layout(params, self.support)
        links = self._layout.links
        self.S = linear_map([link.coordinate for link in links], self.coordinates)
        # θ = Θ q; P solves P S = Θ on the joint rows (exact: P is a signed selection).
        theta_q = linear_map([{k: v for k, v in t.items() if k in self.coordinates} for t in THETA], self.coordinates)
        self.P = np.rint(theta_q @ np.linalg.pinv(self.S))
        if not np.allclose(self.P @ self.S, theta_q, atol=1e-12):
            raise RuntimeError("internal: the joint angles are not a selection of the tree coordinates")
        self._q_from_z = np.linalg.pinv(self.S)  # left inverse on z = S q (S has full column rank)
        self.n_q, self.n_z = len(self.coordinates), len(links)
        self._build()

    # ------------------------------------------------------------------ build
    def _build(self) -> None:
        """The held tree with its contacts (:attr:`mbs`), the rooted chain for RK44, and the query solver.

        The Exudyn items are added in a fixed order, which fixes the layout of the multipliers
        (:meth:`multiplier_layout`): tree and its markers, the held root coordinates, the held point's joint, the
        sliding point's load, the knee lock.
        """
        lay = self._layout
        self.sc = exu.SystemContainer()
        self.mbs = mbs = self.sc.AddSystem()
        springs = spring_control(self.P, self.springs, self.n_z)
        self.tree, self.node, self._markers = create_tree(mbs, lay, self.params.g, springs, 0)
        self._com_markers = [
            mbs.AddMarker(MarkerKinematicTreeRigid(objectNumber=self.tree, linkNumber=i, localPosition=[x, y, 0.0]))
            for i, (x, y) in lay.coms
        ]
        self._com_masses = np.array([lay.links[i].mass for i, _ in lay.coms])
        ground_coordinate = self._add_held_root(mbs)
        self._add_held_point(mbs)
        self._add_knee_lock(mbs, ground_coordinate)
        mbs.Assemble()
        self._rooted: ExudynSystem | None = None
        if self.support == "single":
            rooted_sc = exu.SystemContainer()
            rooted_mbs = rooted_sc.AddSystem()
            tree, node, markers = create_tree(rooted_mbs, lay, self.params.g, springs, len(lay.held))
            rooted_mbs.Assemble()
            embed = np.eye(self.n_z)[:, len(lay.held) :]
            self._rooted = ExudynSystem(rooted_sc, rooted_mbs, tree, node, markers, embed)
        self._main = ExudynSystem(self.sc, mbs, self.tree, self.node, self._markers, np.eye(self.n_z))
        self._query = exu.MainSolverImplicitSecondOrder()
        self._query_settings = simulation_settings(self.settings, end_time=0.0, steps=1, implicit=True)
        self._query.InitializeSolver(mbs, self._query_settings)
        self._query_ready = True

    def _add_held_root(self, mbs: exu.MainSystem) -> int:
        """The coordinate constraints that hold the layout's root coordinates at 0; returns the ground marker."""
        ground_node = mbs.AddNode(NodePointGround())
        ground_coordinate = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=ground_node, coordinate=0))
        self._held = []
        for j in self._layout.held:
            marker = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=self.node, coordinate=j))
            self._held.append(mbs.AddObject(CoordinateConstraint(markerNumbers=[ground_coordinate, marker])))
        return ground_coordinate

    def _add_held_point(self, mbs: exu.MainSystem) -> None:
        """The ground joint of :attr:`held_point` (toe 2, or heel 2 in the rear-heel model), and the sliding point's
        friction load. Only the models that hold a point of foot 2 have the joint: an inactive one would still about
        double the implicit solver's cost per step."""
        self._toe = None
        if self.held_point is not None:
            ground = mbs.AddObject(ObjectGround())
            self._toe_ground = mbs.AddMarker(MarkerBodyPosition(bodyNumber=ground, localPosition=[0.0, 0.0, 0.0]))
            axes = [0, 1, 0] if self.toe_slide else [1, 1, 0]  # sliding: the ground holds the toe's height only
            self._toe = mbs.AddObject(
                SphericalJoint(markerNumbers=[self._toe_ground, self._markers[self.held_point]], constrainedAxes=axes)
            )
        #: the sliding toe's friction force, set per step (exudyn_phase); None in the other models
        self._toe_load = (
            mbs.AddLoad(LoadForceVector(markerNumber=self._markers[str(self.held_point)], loadVector=[0.0, 0.0, 0.0]))
            if self.toe_slide
            else None
        )

    def _add_knee_lock(self, mbs: exu.MainSystem, ground_coordinate: int) -> None:
        """The lock of the stance knee θ2, inactive unless a phase asks for it (none when floating)."""
        self._knee = None
        if self.support != "floating":
            knee_coordinate = int(np.flatnonzero(self.P[1])[0])
            marker = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=self.node, coordinate=knee_coordinate))
            self._knee = mbs.AddObject(
                CoordinateConstraint(markerNumbers=[ground_coordinate, marker], activeConnector=False)
            )

    # ------------------------------------------------------------ coordinates
    def _q(self, name: str, value: object) -> tuple[np.ndarray, bool]:
        return as_samples(name, value, self.n_q)

    def _states(self, **arrays: object) -> tuple[list[np.ndarray], bool]:
        checked = {k: self._q(k, v) for k, v in arrays.items()}
        same_length(**{k: v[0] for k, v in checked.items()})
        return [v[0] for v in checked.values()], all(v[1] for v in checked.values())

    def tree_coordinates(self, q: object) -> np.ndarray:
        """Exudyn tree coordinates z = S q, ``(n, k) → (n, 9)`` (module docstring)."""
        (qa,), single = self._states(q=q)
        z = qa @ self.S.T
        return z[0] if single else z

    def from_tree_coordinates(self, z: object) -> np.ndarray:
        """Multibody coordinates from tree coordinates, ``(n, 9) → (n, k)``; the held root coordinates are dropped."""
        za, single = as_samples("z", z, self.n_z)
        q = za @ self._q_from_z.T
        return q[0] if single else q

    def joint_angles(self, q: object) -> np.ndarray:
        """Relative joint angles θ1..θ6 (3.28), ``(n, k) → (n, 6)``, through the tree: θ = P S q."""
        (qa,), single = self._states(q=q)
        th = qa @ (self.P @ self.S).T
        return th[0] if single else th

    # ------------------------------------------------------------ Exudyn queries
    def _set_state(self, z: np.ndarray, dz: np.ndarray) -> None:
        sd = self.mbs.systemData
        sd.SetODE2Coordinates(z, configuration=exu.ConfigurationType.Current)
        sd.SetODE2Coordinates_t(dz, configuration=exu.ConfigurationType.Current)

    def _ensure_query(self) -> None:
        if not self._query_ready:
            self.mbs.SetObjectParameter(self.tree, "jointForceVector", np.zeros(self.n_z))
            self.mbs.SetObjectParameter(self.tree, "forceUserFunction", 0)
            self.mbs.Assemble()
            self._query.InitializeSolver(self.mbs, self._query_settings)
            self._query_ready = True

    def _mass_and_force(self, z: np.ndarray, dz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exudyn's M(z) ``(9, 9)`` and f(z, ż) ``(9,)`` (no applied torques)."""
        self._set_state(z, dz)
        self._query.ComputeMassMatrix(self.mbs)
        mass = np.array(self._query.GetSystemMassMatrix())
        self._query.ComputeODE2RHS(self.mbs)
        force = np.array(self._query.GetSystemResidual())[: self.n_z]
        return mass, force

    def _tree_terms(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._ensure_query()
        z, dz = q @ self.S.T, dq @ self.S.T
        n = q.shape[0]
        mass = np.empty((n, self.n_z, self.n_z))
        force = np.empty((n, self.n_z))
        for i in range(n):
            mass[i], force[i] = self._mass_and_force(z[i], dz[i])
        return mass, force

    def tree_mass_matrix(self, q: object) -> np.ndarray:
        """Exudyn's mass matrix in tree coordinates ``(n, 9, 9)`` at z = S q."""
        (qa,), single = self._states(q=q)
        mass, _ = self._tree_terms(qa, np.zeros_like(qa))
        return mass[0] if single else mass

    def mass_matrix(self, q: object) -> np.ndarray:
        """A(q) = Sᵀ M(S q) S in the multibody coordinates, ``(n, k) → (n, k, k)`` (compare (3.25))."""
        (qa,), single = self._states(q=q)
        mass, _ = self._tree_terms(qa, np.zeros_like(qa))
        out = np.einsum("ai,nab,bj->nij", self.S, mass, self.S)
        return out[0] if single else out

    def bias_forces(self, q: object, dq: object) -> np.ndarray:
        """C(q, q̇) q̇ + G(q) (+ spring forces B K (θ − θ0)) = −Sᵀ f, ``(n, k)`` (compare (3.9)'s left-hand side)."""
        (qa, dqa), single = self._states(q=q, dq=dq)
        _, force = self._tree_terms(qa, dqa)
        out = -force @ self.S
        return out[0] if single else out

    def generalized_forces(self, q: object, dq: object, ddq: object) -> np.ndarray:
        """Sᵀ (M S q̈ − f) = A q̈ + C q̇ + G (+ springs), ``(n, k)``: what the joints and contacts must supply."""
        (qa, dqa, ddqa), single = self._states(q=q, dq=dq, ddq=ddq)
        mass, force = self._tree_terms(qa, dqa)
        residual = np.einsum("nab,nb->na", mass, ddqa @ self.S.T) - force
        out = residual @ self.S
        return out[0] if single else out

    # ------------------------------------------------------------ kinematics
    def point_positions(self, q: object, points: tuple[str, ...] = POINTS) -> dict[str, np.ndarray]:
        """World positions of named points from Exudyn's tree kinematics, ``{name: (n, 2)}``."""
        for name in points:
            choice("points", name, POINTS)
        (qa,), single = self._states(q=q)
        z = qa @ self.S.T
        out = {name: np.empty((qa.shape[0], 2)) for name in points}
        for i in range(qa.shape[0]):
            self._set_state(z[i], np.zeros(self.n_z))
            for name in points:
                out[name][i] = self._marker(name, exu.OutputVariableType.Position)
        return {k: (v[0] if single else v) for k, v in out.items()}

    def general_state(self, q: object, dq: object) -> tuple[np.ndarray, np.ndarray]:
        """General coordinates and rates ``(n, 9)`` in this model's world frame.

        The absolute angles are the model's coordinates (q_p1 = 0 in single support); the hip position
        and velocity come from Exudyn's kinematics of the tree (the torso joint).
        """
        (qa, dqa), single = self._states(q=q, dq=dq)
        n = qa.shape[0]
        qg, dqg = np.zeros((n, 9)), np.zeros((n, 9))
        for j, name in enumerate(GENERAL_COORDINATES[:7]):
            if name in self.coordinates:
                qg[:, j] = qa[:, self.coordinates.index(name)]
                dqg[:, j] = dqa[:, self.coordinates.index(name)]
        z, dz = qa @ self.S.T, dqa @ self.S.T
        for i in range(n):
            self._set_state(z[i], dz[i])
            qg[i, 7:] = self._marker("hip", exu.OutputVariableType.Position)
            dqg[i, 7:] = self._marker("hip", exu.OutputVariableType.Velocity)
        return (qg[0], dqg[0]) if single else (qg, dqg)

    def point_velocities(self, q: object, dq: object, points: tuple[str, ...] = POINTS) -> dict[str, np.ndarray]:
        """World velocities of named points from Exudyn's tree kinematics, ``{name: (n, 2)}``."""
        for name in points:
            choice("points", name, POINTS)
        (qa, dqa), single = self._states(q=q, dq=dq)
        z, dz = qa @ self.S.T, dqa @ self.S.T
        out = {name: np.empty((qa.shape[0], 2)) for name in points}
        for i in range(qa.shape[0]):
            self._set_state(z[i], dz[i])
            for name in points:
                out[name][i] = self._marker(name, exu.OutputVariableType.Velocity)
        return {k: (v[0] if single else v) for k, v in out.items()}

    def kinetic_energy(self, q: object, dq: object) -> np.ndarray:
        """½ q̇ᵀ A q̇ ``(n,)`` (J) with Exudyn's mass matrix, (3.3)."""
        (qa, dqa), single = self._states(q=q, dq=dq)
        out = 0.5 * np.einsum("ni,nij,nj->n", dqa, self.mass_matrix(qa), dqa)
        return out[0] if single else out

    def _marker(self, name: str, kind: exu.OutputVariableType) -> np.ndarray:
        return np.asarray(self.mbs.GetMarkerOutput(self._markers[name], kind, exu.ConfigurationType.Current))[:2]

    def _tree_jacobian(self, rows: list[tuple[str, str]]) -> np.ndarray:
        """Jacobian ``(len(rows), 9)`` in tree coordinates at the current configuration.

        rows: ``(point, "x"|"y")`` for a point velocity component, or ``(link name, "angle")`` for a
        link's angular velocity; each column is Exudyn's output velocity for a unit ż.
        """
        sd = self.mbs.systemData
        jac = np.empty((len(rows), self.n_z))
        for j in range(self.n_z):
            unit = np.zeros(self.n_z)
            unit[j] = 1.0
            sd.SetODE2Coordinates_t(unit, configuration=exu.ConfigurationType.Current)
            for r, (what, comp) in enumerate(rows):
                if comp == "angle":
                    link = [lk.name for lk in self._layout.links].index(what)
                    marker = self._com_marker_of(link)
                    jac[r, j] = self.mbs.GetMarkerOutput(
                        marker, exu.OutputVariableType.AngularVelocity, exu.ConfigurationType.Current
                    )[2]
                else:
                    v = self._marker(what, exu.OutputVariableType.Velocity)
                    jac[r, j] = v[0] if comp == "x" else v[1]
        return jac

    def _com_marker_of(self, link: int) -> int:
        for marker, (i, _) in zip(self._com_markers, self._layout.coms, strict=True):
            if i == link:
                return marker
        raise ValueError(f"link {link} has no body")

    def point_jacobian(self, q: object, point: str) -> np.ndarray:
        """Jacobian ``(n, 2, k)`` of a named point in the multibody coordinates, from Exudyn's kinematics."""
        choice("point", point, POINTS)
        (qa,), single = self._states(q=q)
        z = qa @ self.S.T
        out = np.empty((qa.shape[0], 2, self.n_q))
        for i in range(qa.shape[0]):
            self._set_state(z[i], np.zeros(self.n_z))
            out[i] = self._tree_jacobian([(point, "x"), (point, "y")]) @ self.S
        return out[0] if single else out

    # --------------------------------------------------------- inverse dynamics
    def contact_forces(self, q: object, dq: object, ddq: object, R2x: object | None = None) -> ContactForces:
        """Joint torques and contact reactions for a given motion, from Exudyn's M and f.

        With r = M(z) z̈ − f(z, ż) in tree coordinates (z = S q, ż = S q̇, z̈ = S q̈), Γ and the reactions are rows
        of r: single support (3.9), (3.11), (3.14); double support (3.15)–(3.20), where the toe force enters through
        Exudyn's toe Jacobian and R2x = None chooses it as the analytic model does (annex D); floating, Γ and the
        base rows (:mod:`multibody.exudyn_forces`).

        Args:
            q, dq, ddq: ``(n, k)`` or ``(k,)`` in the model's coordinates.
            R2x: double support only: rear-toe horizontal reaction (N), scalar or ``(n,)``.
        """
        (qa, dqa, ddqa), single = self._states(q=q, dq=dq, ddq=ddq)
        r2x = checked_r2x(R2x, qa.shape[0], self.support)
        mass, force = self._tree_terms(qa, dqa)
        r = np.einsum("nab,nb->na", mass, ddqa @ self.S.T) - force
        out = forces_from_residual(self, qa, r, r2x)
        if single:
            return ContactForces(*(getattr(out, f)[0] for f in ContactForces.__dataclass_fields__))
        return out

    def inverse_dynamics(self, q: object, dq: object, ddq: object, R2x: object | None = None) -> np.ndarray:
        """Actuator torques Γ1..Γ6 ``(n, 6)`` for a motion, from Exudyn's M and f (see :meth:`contact_forces`)."""
        return self.contact_forces(q, dq, ddq, R2x).torque

    # ------------------------------------------------------------- simulation
    def multiplier_layout(self) -> dict[str, np.ndarray]:
        """Indices into Exudyn's AE coordinates (the Lagrange multipliers λ) of each constraint.

        Keys: ``"foot"`` (single: the x, y, φ1 root constraints), ``"heel"`` (double: x, y), ``"toe"``
        (the toe joint's x, y, z rows, z inactive: double support and the rear-toe model), ``"rear_heel"`` (the
        rear-heel model's heel joint, the same rows) and ``"knee"`` (the stance-knee lock).
        """
        sd = self.mbs.systemData
        out: dict[str, np.ndarray] = {}
        if self._held:
            key = "foot" if self.support == "single" else "heel"
            out[key] = np.array([sd.GetObjectLTGAE(c)[0] for c in self._held])
        if self._toe is not None:
            out["rear_heel" if self.rear_heel else "toe"] = np.array(sd.GetObjectLTGAE(self._toe))
        if self._knee is not None:
            out["knee"] = np.array(sd.GetObjectLTGAE(self._knee))
        return out

    def reactions(self, lam: np.ndarray) -> dict[str, np.ndarray]:
        """Contact reactions from Exudyn's multipliers λ ``(m, n_ae)`` (rows of :attr:`PhaseRecord.lam`).

        Exudyn's equations are M z̈ = f − C_zᵀ λ, so the force a constraint exerts on its coordinates is −C_zᵀ λ:

        * single: ``R1 (m, 2)`` ground reaction on foot 1, ``M1 (m,)`` its moment about the stance ankle, and for
          the rear-toe (rear-heel) model ``R2 (m, 2)`` on toe 2 (heel 2);
        * double: ``R1 (m, 2)`` on heel 1 and ``R2 (m, 2)`` on toe 2;
        * ``knee (m,)``: the torque the lock applies to the stance knee θ2 (0 when unlocked).
        """
        lam = np.atleast_2d(np.asarray(lam, dtype=float))
        idx = self.multiplier_layout()
        out: dict[str, np.ndarray] = {}
        if "foot" in idx:
            out["R1"] = -lam[:, idx["foot"][:2]]
            out["M1"] = -lam[:, idx["foot"][2]]
        if "heel" in idx:
            out["R1"] = -lam[:, idx["heel"]]
        for key in ("toe", "rear_heel"):
            if key in idx:
                out["R2"] = -lam[:, idx[key][:2]]
        if "knee" in idx:
            out["knee"] = -lam[:, idx["knee"][0]]
        return out

    def simulate(
        self,
        q0: object,
        dq0: object,
        duration: float,
        torque: TorqueLaw | None = None,
        sampling: str = "continuous",
        *,
        options: PhaseOptions | None = None,
        **fields: Any,
    ) -> PhaseRecord:
        """Integrate one contact phase with Exudyn's solver from (q0, q̇0) for ``duration`` or until an event.

        Args:
            q0, dq0: ``(k,)`` initial state in the model's coordinates. Double support and the rear-contact models:
                the held point must be on the ground and at rest; its ground point is placed under it. Knee lock:
                θ̇2 must be 0.
            duration: longest phase duration (s); the phase runs whole steps of ``settings.step``.
            torque: the torque law ``torque(t, q, dq) -> (6,)`` (N·m, absolute time t = t0 + local time);
                None for a passive robot.
            sampling: ``"continuous"``: the law is Exudyn's ``forceUserFunction`` of the tree, called at every
                evaluation of the equations (the implicit solver sees Γ(t, q, q̇) itself), so it must be a pure
                function of (t, q, q̇): Exudyn also calls it in the trial steps of the event search.
                ``"step"``: a per-step hook, called once per step at the *start* of the step and held over the
                step, as a co-simulation master does with an FMU. It is called exactly once per step actually
                taken and never during the event search; the step that ends at an event is shorter than h.
                A step law may also set a joint damper per step (``joint_damping``, :mod:`multibody.exudyn_phase`).
            options: when the phase starts and what ends it (:class:`PhaseOptions`); default: ``PhaseOptions()``.
            **fields: fields of :class:`PhaseOptions` by name (``t0=…, events=…, knee_lock=…``), replacing those of
                ``options``.

        The rear-toe model (``ExudynBiped("single", rear_toe=True)``) holds toe 2 on the ground where it is, foot 2
        free to turn about it: the rear-toe contact of a leaving foot that came back onto its toe
        (:mod:`multibody.exudyn_simulation`). Its phase ends at the first sample where the toe's normal reaction R2y
        is ≤ 0 (``contact_event="release"``), not located inside the step (the contact holds the toe for at most
        that last step). The rear-heel model (``ExudynBiped("single", rear_heel=True)``) does the same with heel 2.

        Returns:
            A :class:`PhaseRecord`: every step plus the event state. A point of ``events`` that starts on the
            ground and goes down without having left it, or a ``watch`` point that reaches the ground, gives
            ``status="violation"``; a failing Newton iteration gives ``status="solver_failure"``.
        """
        if options is None:
            options = PhaseOptions()
        if not isinstance(options, PhaseOptions):
            raise ValueError(f"options must be a PhaseOptions or None, got {type(options).__name__}")
        if fields:
            options = dataclasses.replace(options, **fields)
        (q0a, dq0a), _ = self._states(q0=q0, dq0=dq0)
        options = check_phase(self, duration, torque, sampling, options)
        z0, dz0 = self.S @ q0a[0], self.S @ dq0a[0]
        self._check_contact(z0, dz0, options.knee_lock)
        run = _PhaseRun(self, torque, sampling, options)
        embed = run.sys.embed.T  # tree coordinates → coordinates of the integrated system
        return run.execute(embed @ z0, embed @ dz0, float(duration))

    def _equivalent_multipliers(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """Single support, RK44: the multipliers the held tree's constraints would carry for (q, q̇, q̈).

        λ_foot = −(M S q̈ − f)[root rows] from Exudyn's M and f of the held tree (:meth:`contact_forces`);
        the knee lock is inactive (0). Same layout as the implicit run's AE coordinates.
        """
        layout = self.multiplier_layout()
        lam = np.zeros((q.shape[0], 1 + max(int(np.max(v)) for v in layout.values())))
        forces = self.contact_forces(q, dq, ddq)
        lam[:, layout["foot"]] = -np.column_stack([forces.R1, forces.M1])
        return lam

    def toe_ground_x(self) -> float:
        """x of the ground point that holds toe 2 (heel 2) in the current/last phase (m): double support (origin heel
        1), or the rear-toe (rear-heel) contact's single support (origin below the stance ankle)."""
        if self._toe is None:
            raise ValueError("toe_ground_x: only the double-support, rear-toe and rear-heel models hold a point")
        return float(self.mbs.GetMarkerParameter(self._toe_ground, "localPosition")[0])

    def _check_contact(self, z0: np.ndarray, dz0: np.ndarray, knee_lock: bool) -> None:
        """Place the held point's ground point and the knee lock for a phase starting at (z0, ż0)."""
        self._set_state(z0, dz0)
        if self._toe is not None:
            self._place_held_point()
        if self._knee is not None:
            knee = int(np.flatnonzero(self.P[1])[0])
            if knee_lock and abs(dz0[knee]) > CONTACT_TOLERANCE:
                raise ValueError(f"dq0: the knee lock needs the stance knee at rest, its rate is {dz0[knee]:.3e} rad/s")
            self.mbs.SetObjectParameter(self._knee, "offset", float(z0[knee]))
            self.mbs.SetObjectParameter(self._knee, "activeConnector", bool(knee_lock))

    def _place_held_point(self) -> None:
        """The held point's ground point under it, at the current state; it must be on the ground and at rest."""
        if self.support == "double":
            where = "in double support"
        else:
            where = "for the rear-heel contact" if self.rear_heel else "for the rear-toe contact"
        point = str(self.held_point)
        name = f"{point[:-1]} 2"
        pos = self._marker(point, exu.OutputVariableType.Position)
        vel = self._marker(point, exu.OutputVariableType.Velocity)
        if abs(pos[1]) > CONTACT_TOLERANCE:
            raise ValueError(f"q0: {name} must be on the ground {where}, it is at y = {pos[1]:.3e} m")
        held = vel[1:2] if self.toe_slide else vel  # the sliding toe is held in y only: it may start sliding
        if np.max(np.abs(held)) > CONTACT_TOLERANCE:
            raise ValueError(f"dq0: {name} must be at rest {where}, its velocity is {vel.tolist()} m/s")
        self.mbs.SetMarkerParameter(self._toe_ground, "localPosition", [float(pos[0]), 0.0, 0.0])

    # ----------------------------------------------------------------- energy
    def energy(self, q: object, dq: object) -> np.ndarray:
        """Total mechanical energy ``(n,)`` (J) from Exudyn: ½ żᵀ M ż + Σ m g y_CoM + springs (3.3), (3.5), (3.23).

        Potential energy is measured from y = 0 of the model's world frame.
        """
        (qa, dqa), single = self._states(q=q, dq=dq)
        mass, _ = self._tree_terms(qa, dqa)
        dz = dqa @ self.S.T
        kinetic = 0.5 * np.einsum("na,nab,nb->n", dz, mass, dz)
        z = qa @ self.S.T
        potential = np.empty(qa.shape[0])
        for i in range(qa.shape[0]):
            self._set_state(z[i], dz[i])
            heights = [
                self.mbs.GetMarkerOutput(m, exu.OutputVariableType.Position, exu.ConfigurationType.Current)[1]
                for m in self._com_markers
            ]
            potential[i] = self.params.g * float(np.dot(self._com_masses, heights))
        total = kinetic + potential
        if self.springs is not None:
            total = total + self.springs.energy(z @ self.P.T)
        return total[0] if single else total

    # ----------------------------------------------------------------- impact
    def impact(
        self, kind: str, q: object, dq: object, friction: float | None = None
    ) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
        """Exudyn's own impact map (floating model only), (3.35), (3.39), (3.42), (3.45), (3.46).

        Solves ``[M, −Jᵀ; J, 0] [ż⁺; I] = [M ż⁻; 0]`` with Exudyn's mass matrix M of the free robot and
        the Jacobian J of what is held after the impact (:mod:`multibody.exudyn_impact`). Kinds as
        :mod:`multibody.impacts`.

        Args:
            kind: one of :data:`multibody.IMPACT_KINDS`.
            q, dq: general coordinates and pre-impact velocity ``(9,)`` or ``(n, 9)``.
            friction: c = ±μ: the rear toe slides through the impact (:mod:`multibody.impacts`, "Sliding rear
                toe"), the same system with Exudyn's mass matrix and Jacobian.

        Returns:
            ``dq_plus`` ``(n, 9)``, impulses ``(n, m)`` and their labels (the order of :mod:`multibody.impacts`).
        """
        if friction is not None and kind not in SLIDING_KINDS:
            raise ValueError(
                f"friction: only the rear toe or heel slides through an impact ({SLIDING_KINDS}); got {kind!r}"
            )
        if self.support != "floating":
            raise ValueError("impact: the impact map needs the floating model (ExudynBiped('floating'))")
        kind = choice("kind", kind, IMPACT_KINDS)
        (qa, dqa), single = self._states(q=q, dq=dq)
        rows, labels, knee = impact_rows(kind)
        n = qa.shape[0]
        mass, _ = self._tree_terms(qa, dqa)
        z, dz = qa @ self.S.T, dqa @ self.S.T
        dq_plus = np.empty((n, self.n_q))
        impulse = np.empty((n, len(rows) + len(knee)))
        for i in range(n):
            self._set_state(z[i], dz[i])
            jac = self._tree_jacobian(rows)
            if knee:
                jac = np.vstack([jac, self.P[[k - 1 for k in knee]]])
            dz_plus, impulse[i] = solve_impact(mass[i], jac, dz[i], kind, labels, friction)
            dq_plus[i] = self._q_from_z @ dz_plus
        if single:
            return dq_plus[0], impulse[0], labels
        return dq_plus, impulse, labels
