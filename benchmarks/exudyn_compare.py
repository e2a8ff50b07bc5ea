"""fbl against Exudyn, side by side: the same planar model in both engines, same integrator, same step.

Any compiled fbl ``Model`` is translated element by element into an Exudyn MainSystem
(``to_exudyn``): each Body becomes a NodeRigidBody2D (reference coordinates = the fbl build
pose, initial displacement = the fbl start pose minus it) with an ObjectRigidBody2D; ground an
ObjectGround (and a ground node for coordinate markers); a Revolute an ObjectJointRevolute2D
between body-position markers; a Prismatic an ObjectJointPrismatic2D (axis fixed in body i,
relative rotation locked); a RotationalSpring an ObjectConnectorCoordinateSpringDamper on the
two rotation coordinates; a TranslationalSpring an ObjectConnectorSpringDamper; gravity a
LoadMassProportional per body; constant torques/forces LoadTorqueVector/LoadForceVector; a
revolute Driver an ObjectConnectorCoordinate on the two rotation coordinates whose offset user
function returns the prescribed relative angle. The driving torque is read from that
constraint's Lagrange multiplier (fbl's sign: positive along the driven coordinate).

Both engines then integrate with index-3 generalized-alpha (Arnold & Bruls), the study's
rho_inf, the same fixed step and end time, from the same pose at rest: the fbl static
equilibrium with the driver at its t = 0 value. The step is the largest t_end / n not above
--step (6.998e-4 s for 7e-4 over 1 s), so that both take the same n equal steps and their
outputs fall on one time grid; torques are compared for t > 0 (Exudyn stores no multiplier
for the initial state). Wall time is the integration call alone
(fbl ``multibody.simulate``, Exudyn ``mbs.SolveDynamic``; model building, the equilibrium and
``mbs.Assemble`` are outside the clock), in the same process, one thread each.

Exudyn settings: GeneralizedAlpha, useIndex2Constraints=False, useNewmark=False,
spectralRadius=rho_inf, fixed step (adaptiveStep=False), computeInitialAccelerations=True,
modified Newton (Exudyn's default useModifiedNewton=True; fbl also reuses its factorisation;
--full-newton for a fresh Jacobian every iteration), analytic Jacobians
(numericalDifferentiation.forODE2/forAE = False; Exudyn differentiates connectors where it
has no analytic Jacobian), relative/absolute Newton tolerance --exu-rtol/--exu-atol, sparse
LU (EigenSparse), parallel.numberOfThreads = 1, sensors stored in memory (no files).

Motion: the thesis study (studies/thesis.yaml) with every link at N LPM units and a 0.5 s
quintic quarter-turn then 0.5 s of hold (as benchmarks/simulate.py). Before the six-bar the
script checks the translation on three small cases (--no-checks skips them): a horizontal
arm held against gravity (torque must be +m g d), a free pendulum (angle time series) and
the rigid four-bar of studies/fourbar.yaml (driving torque time series).

    pip install '.[bench]'                         # installs exudyn
    python benchmarks/exudyn_compare.py            # RRR-RR, FFF-RR, FFF-FF at N = 10, 20
    python benchmarks/exudyn_compare.py --units 10 --patterns FFF-RR --step 5e-4

Columns: pattern, N, bodies, coordinates, step, wall time per simulated second (fbl, Exudyn)
and their ratio, peak |driving torque| of each and their relative difference, max |torque
difference| over the run relative to the fbl peak, and the peak transverse deflection of the
coupler b's mid point from its pin-to-pin chord (flexible b only) in each engine.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import fbl_cli.cli  # noqa: F401  (the fbl command's environment: single-threaded BLAS, set before numpy loads)
import numpy as np

from fbl_cli import multibody as mb
from fbl_cli.schema.load import load_study
from fbl_cli.mechanism import build, build_sixbar
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema import ReferenceMotion, Segment

try:
    import exudyn as exu
    from exudyn import itemInterface as ei
except ImportError:  # pragma: no cover
    sys.exit("exudyn is not installed: pip install '.[bench]' (or pip install exudyn)")

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "studies" / "thesis.yaml"


# ---------------------------------------------------------------------------------------------
# translation
# ---------------------------------------------------------------------------------------------
class ExudynModel:
    """An Exudyn system built from an fbl model, and the item numbers needed to read it back."""

    def __init__(self, model: mb.Model, q_start: np.ndarray | None = None, v_start: np.ndarray | None = None):
        model.require_compiled()
        self.model = model
        self.SC = exu.SystemContainer()
        self.mbs = mbs = self.SC.AddSystem()
        q_ref = model.initial_coordinates()  # the build pose: every fbl body-fixed point refers to it
        q_start = q_ref if q_start is None else np.asarray(q_start, float)
        v_start = np.zeros_like(q_ref) if v_start is None else np.asarray(v_start, float)
        self.q_ref = q_ref
        self.ground = mbs.AddObject(ei.ObjectGround(referencePosition=[0.0, 0.0, 0.0]))
        self.ground_node = mbs.AddNode(ei.NodePointGround(referenceCoordinates=[0.0, 0.0, 0.0]))
        self.nodes, self.objects = [], []
        for k, b in enumerate(model.bodies):
            s = slice(3 * k, 3 * k + 3)
            n = mbs.AddNode(ei.NodeRigidBody2D(referenceCoordinates=list(q_ref[s]),
                                               initialCoordinates=list(q_start[s] - q_ref[s]),
                                               initialVelocities=list(v_start[s])))
            o = mbs.AddObject(ei.ObjectRigidBody2D(nodeNumber=n, mass=b.mass, inertia=b.inertia))
            self.nodes.append(n)
            self.objects.append(o)
        g = model.gravity
        if np.any(g != 0):
            for o in self.objects:
                m = mbs.AddMarker(ei.MarkerBodyMass(bodyNumber=o))
                mbs.AddLoad(ei.LoadMassProportional(markerNumber=m, loadVector=[g[0], g[1], 0.0]))

        self._rot_markers: dict[str, int] = {}
        for j in model.revolutes:
            m0 = self._position_marker(j.body_i, j.at)
            m1 = self._position_marker(j.body_j, j.at if j.at_j is None else j.at_j)
            mbs.AddObject(ei.ObjectJointRevolute2D(markerNumbers=[m0, m1]))
        for p in model.prismatics:
            # Exudyn: (p1 - p0).A1 n1 = 0 and (A0 t0).(A1 n1) = 0, t0 in body i's frame, n1 in body j's:
            # the second row holds the relative rotation (constrainRotation=True), as fbl's angle row does
            u = np.asarray(p.axis, float) / np.linalg.norm(p.axis)
            t0 = self._local_vector(p.body_i, u)
            n1 = self._local_vector(p.body_j, np.array([-u[1], u[0]]))
            m0 = self._rigid_marker(p.body_i, p.at)
            m1 = self._rigid_marker(p.body_j, p.at)
            mbs.AddObject(ei.ObjectJointPrismatic2D(markerNumbers=[m0, m1], axisMarker0=[t0[0], t0[1], 0.0],
                                                    normalMarker1=[n1[0], n1[1], 0.0], constrainRotation=True))
        for k, s in enumerate(model.rotational_springs):
            # coordinate markers see displacements from the reference: subtract the reference relative angle
            off = model.rs_rest[k] - (self._ref_angle(s.body_j) - self._ref_angle(s.body_i))
            mbs.AddObject(ei.ObjectConnectorCoordinateSpringDamper(
                markerNumbers=[self._rotation_marker(s.body_i), self._rotation_marker(s.body_j)],
                stiffness=s.stiffness, damping=s.damping, offset=off))
        for k, s in enumerate(model.translational_springs):
            m0 = self._position_marker(s.body_i, s.point_i)
            m1 = self._position_marker(s.body_j, s.point_j)
            mbs.AddObject(ei.ObjectConnectorSpringDamper(markerNumbers=[m0, m1], referenceLength=model.ts_rest[k],
                                                         stiffness=s.stiffness, damping=s.damping))
        for tq in model.torques:
            if tq.value is None or callable(tq.value):
                raise NotImplementedError(f"torque {tq.name!r}: only constant torques are translated")
            if tq.body != mb.GROUND and tq.value != 0:
                mbs.AddLoad(ei.LoadTorqueVector(markerNumber=self._rigid_marker(tq.body, None),
                                                loadVector=[0.0, 0.0, tq.direction * tq.value]))
        for fc in model.forces:
            if callable(fc.value):
                raise NotImplementedError(f"force {fc.name!r}: only constant forces are translated")
            if fc.body != mb.GROUND:
                mbs.AddLoad(ei.LoadForceVector(markerNumber=self._position_marker(fc.body, fc.at),
                                               loadVector=[fc.value[0], fc.value[1], 0.0]))

        # drivers: fbl row theta_j - theta_i - offset - f(t) = 0, torque = -lambda along the coordinate.
        # Exudyn's coordinate constraint: q_m1 - q_m0 - UF(t) = 0 on displacement coordinates.
        self.drivers = []
        revolutes = {j.name for j in model.revolutes}
        for k, d in enumerate(d for d in model.drivers if d.joint in revolutes):
            jt = model.joint(d.joint)
            base = model.dr_offset[k] - (self._ref_angle(jt.body_j) - self._ref_angle(jt.body_i))
            motion = d.motion

            def offset_uf(mbs_, t, item, l_off, motion=motion, base=base):
                return base + float(motion(t)[0])

            o = mbs.AddObject(ei.ObjectConnectorCoordinate(
                markerNumbers=[self._rotation_marker(jt.body_i), self._rotation_marker(jt.body_j)],
                offset=base, offsetUserFunction=offset_uf))
            self.drivers.append(o)
        if len(self.drivers) != len(model.drivers):
            raise NotImplementedError("only drivers on revolute joints are translated")
        self.driver_sensors = []
        self.node_sensors: dict[int, int] = {}

    # -- helpers -------------------------------------------------------------------------------
    def _ref_angle(self, body: str) -> float:
        return 0.0 if body == mb.GROUND else self.q_ref[3 * self.model.body_index(body) + 2]

    def _body(self, body: str) -> int:
        return self.ground if body == mb.GROUND else self.objects[self.model.body_index(body)]

    def _local_vector(self, body: str, u: np.ndarray) -> np.ndarray:
        th = self._ref_angle(body)
        c, s = np.cos(th), np.sin(th)
        return np.array([c * u[0] + s * u[1], -s * u[0] + c * u[1]])

    def _local(self, body: str, at) -> list[float]:
        if at is None:
            return [0.0, 0.0, 0.0]
        p = self.model.local_point(body, at, self.q_ref)
        return [float(p[0]), float(p[1]), 0.0]

    def _position_marker(self, body: str, at) -> int:
        return self.mbs.AddMarker(ei.MarkerBodyPosition(bodyNumber=self._body(body), localPosition=self._local(body, at)))

    def _rigid_marker(self, body: str, at) -> int:
        return self.mbs.AddMarker(ei.MarkerBodyRigid(bodyNumber=self._body(body), localPosition=self._local(body, at)))

    def _rotation_marker(self, body: str) -> int:
        if body not in self._rot_markers:
            if body == mb.GROUND:
                m = self.mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=self.ground_node, coordinate=0))
            else:
                m = self.mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=self.nodes[self.model.body_index(body)],
                                                               coordinate=2))
            self._rot_markers[body] = m
        return self._rot_markers[body]

    # -- recording and running ----------------------------------------------------------------
    def record(self, bodies: list[str] = ()):
        """Store the driver multipliers, and the coordinates of ``bodies``, at every step (in memory)."""
        Force = exu.OutputVariableType.Force
        self.driver_sensors = [self.mbs.AddSensor(ei.SensorObject(objectNumber=o, storeInternal=True, writeToFile=False,
                                                                  outputVariableType=Force)) for o in self.drivers]
        for b in bodies:
            if b == mb.GROUND:
                continue
            k = self.model.body_index(b)
            if k not in self.node_sensors:
                self.node_sensors[k] = self.mbs.AddSensor(ei.SensorNode(
                    nodeNumber=self.nodes[k], storeInternal=True, writeToFile=False, outputVariableType=exu.OutputVariableType.Coordinates))

    def settings(self, t_end: float, step: float, rho_inf: float, rtol: float, atol: float,
                 modified_newton: bool = True, threads: int = 1):
        s = exu.SimulationSettings()
        ti = s.timeIntegration
        ti.endTime = t_end
        ti.numberOfSteps = int(round(t_end / step))
        ti.adaptiveStep = False
        ti.verboseMode = 0
        ti.generalizedAlpha.spectralRadius = rho_inf
        ti.generalizedAlpha.useIndex2Constraints = False
        ti.generalizedAlpha.useNewmark = False
        ti.generalizedAlpha.computeInitialAccelerations = True
        ti.newton.useModifiedNewton = modified_newton
        ti.newton.relativeTolerance = rtol
        ti.newton.absoluteTolerance = atol
        ti.newton.numericalDifferentiation.forODE2 = False
        ti.newton.numericalDifferentiation.forAE = False
        s.linearSolver.solverType = exu.LinearSolverType.EigenSparse
        s.parallel.numberOfThreads = threads
        s.solution.file.write = False
        s.solution.sensors.writePeriod = step
        s.show.statistics = False
        s.show.computationTime = False
        s.show.globalTimers = False
        return s

    def run(self, settings) -> float:
        """Assemble (outside the clock), integrate; returns the wall time of the integration."""
        self.mbs.Assemble()
        t0 = time.perf_counter()
        ok = self.mbs.SolveDynamic(settings)
        wall = time.perf_counter() - t0
        if ok is False:
            raise RuntimeError("Exudyn SolveDynamic did not finish")
        it = self.mbs.sys["dynamicSolver"].it
        self.iterations, self.jacobians, self.steps = it.newtonStepsCount, it.newtonJacobiCount, it.currentStepIndex
        return wall

    def driver_torque(self, k: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(time, torque) of driver k, fbl's sign (the torque the driver applies along its coordinate)."""
        data = self.mbs.GetSensorStoredData(self.driver_sensors[k])
        # Exudyn's multiplier enters as C_q^T lambda on the left of the equations, like fbl's, and the
        # constraint has fbl's gradient (m0 = body i, m1 = body j): the applied torque is -lambda
        return data[:, 0], -data[:, 1]

    def coordinates(self) -> tuple[np.ndarray, np.ndarray]:
        """(time, Q) with Q in fbl's absolute coordinates; bodies without a sensor stay at the build pose."""
        first = next(iter(self.node_sensors.values()))
        t = self.mbs.GetSensorStoredData(first)[:, 0]
        Q = np.tile(self.q_ref, (len(t), 1))
        for k, sn in self.node_sensors.items():
            Q[:, 3 * k:3 * k + 3] += self.mbs.GetSensorStoredData(sn)[:, 1:4]
        return t, Q


def grid_step(t_end: float, step: float) -> float:
    """The step both engines take: the largest t_end / n not above ``step`` (Exudyn needs a whole
    number of equal steps; fbl would otherwise shorten its last step), so the time grids coincide."""
    return t_end / int(np.ceil(t_end / step - 1e-9))


def on_grid(t_src, x_src, t):
    return np.interp(t, t_src, x_src)


def sensor_bodies(sensor: mb.Sensor) -> list[str]:
    """Bodies a point-based sensor reads (ChordDeflection / ChordAngle)."""
    return [p[0] for p in (getattr(sensor, "start", None), getattr(sensor, "end", None),
                           getattr(sensor, "node", None)) if p]


# ---------------------------------------------------------------------------------------------
# checks on small models
# ---------------------------------------------------------------------------------------------
def _exu_opts(a):
    return dict(rtol=a.exu_rtol, atol=a.exu_atol, modified_newton=not a.full_newton)


def check_holding_arm(a):
    """A horizontal arm (centre of mass d = 0.3 m right of the pivot) held by a driver: torque = +m g d."""
    m, d, g = 0.5, 0.3, 9.81
    model = mb.Model(gravity=(0.0, -g))
    model.add(mb.Body("arm", m, m * 0.6 ** 2 / 12, (d, 0.0), 0.0))
    model.add(mb.Revolute("pivot", mb.GROUND, "arm", (0.0, 0.0)))
    model.add(mb.Driver("hold", "pivot", motion=lambda t: (0.0, 0.0, 0.0)))
    model.compile()
    res = mb.simulate(model, 0.1, step=1e-3, rho_inf=a.rho)
    tau_fbl = res.sensor(model, mb.DriverLoad("tau", driver="hold"))
    ex = ExudynModel(model)
    ex.record()
    ex.run(ex.settings(0.1, 1e-3, a.rho, **_exu_opts(a)))
    _, tau_exu = ex.driver_torque()
    want = m * g * d
    print(f"holding arm: m g d = {want:.6f} N m, fbl {tau_fbl[-1]:.6f}, Exudyn {tau_exu[-1]:.6f} N m")
    return abs(tau_fbl[-1] - want) < 1e-8 * want and abs(tau_exu[-1] - want) < 1e-6 * want


def check_pendulum(a):
    """Free compound pendulum released from the horizontal (studies/pendulum.yaml): angle time series."""
    st = load_study(ROOT / "studies" / "pendulum.yaml")
    built = build(st)
    model = built.model
    t_end, h = 1.0, 1e-3
    res = mb.simulate(model, t_end, step=h, rho_inf=a.rho)
    ex = ExudynModel(model)
    ex.record([b.name for b in model.bodies])
    ex.run(ex.settings(t_end, h, a.rho, **_exu_opts(a)))
    t, Q = ex.coordinates()
    th_fbl, th_exu = res.q[:, 2], on_grid(t, Q[:, 2], res.t)
    err = np.max(np.abs(th_exu - th_fbl))
    print(f"pendulum: angle range {th_fbl.min():.4f}..{th_fbl.max():.4f} rad, "
          f"max |angle difference| {err:.2e} rad over {t_end} s at h = {h}")
    return err < 1e-4


def check_fourbar(a):
    """Rigid crank-rocker four-bar of studies/fourbar.yaml, one crank turn: driving torque time series."""
    st = load_study(ROOT / "studies" / "fourbar.yaml")
    built = build(st)
    model = built.model
    ref = built.reference
    h = 1e-3
    start = mb.equilibrium(model)
    res = mb.simulate(model, ref.end_time, step=h, q0=start.q, rho_inf=a.rho)
    tau_fbl = res.sensor(model, mb.DriverLoad("tau", driver=built.driver))
    ex = ExudynModel(model, start.q)
    ex.record()
    ex.run(ex.settings(ref.end_time, h, a.rho, **_exu_opts(a)))
    t, tau = ex.driver_torque()
    tau_exu = on_grid(t, tau, res.t)
    peak = np.max(np.abs(tau_fbl))
    err = np.max(np.abs(tau_exu[1:] - tau_fbl[1:])) / peak
    print(f"four-bar: peak torque fbl {peak:.6f}, Exudyn {np.max(np.abs(tau_exu)):.6f} N m, "
          f"max |difference| / peak {err:.2e} (t > 0)")
    return err < 1e-4


# ---------------------------------------------------------------------------------------------
# six-bar
# ---------------------------------------------------------------------------------------------
def configure(units: int):
    """The thesis study with every link at ``units`` LPM units and a quarter-turn + hold."""
    st = load_study(STUDY)
    links = {k: getattr(st.links, k).model_copy(update={"lpm_units": units}) for k in ("a", "b", "c", "r", "r1")}
    motion = ReferenceMotion(start=0.0, segments=(Segment(target=np.pi / 2, duration=0.5, hold=0.5),))
    return st.model_copy(update={"links": st.links.model_copy(update=links), "reference": motion})


def mid_deflection_sensor(built) -> mb.ChordDeflection | None:
    """Transverse deflection of coupler b's mid point from its pin-to-pin chord (flexible b only)."""
    if "b" not in built.deflection_sensors:
        return None
    b = built.links["b"]
    s0, s1 = b.breaks[0], b.breaks[-1]
    return mb.ChordDeflection("b_mid", "m", b.point(s0), b.point(s1), b.point(0.5 * (s0 + s1)))


def compare_sixbar(study, pattern: str, step: float, a):
    """Both engines on one six-bar case; the fastest of ``a.repeat`` runs each (interleaved)."""
    ref = Reference.from_schema(study.reference)
    step = grid_step(ref.end_time, step)
    built = build_sixbar(study, pattern, reference=ref)
    model = built.model
    rho = study.integrator.rho_inf if a.rho is None else a.rho
    start = mb.equilibrium(model)
    if not start.success:
        raise RuntimeError(f"fbl equilibrium: {start.message}")
    tau_s = mb.DriverLoad("tau", driver=built.driver)
    mid = mid_deflection_sensor(built)

    wall_fbl, wall_exu = np.inf, np.inf
    for _ in range(max(1, a.repeat)):
        t0 = time.perf_counter()
        res = mb.simulate(model, ref.end_time, step=step, q0=start.q, rho_inf=rho)
        wall_fbl = min(wall_fbl, time.perf_counter() - t0)
        if not res.success:
            raise RuntimeError(f"fbl: {res.message}")
        ex = ExudynModel(model, start.q)
        ex.record(sensor_bodies(mid) if mid else [])
        wall_exu = min(wall_exu, ex.run(ex.settings(ref.end_time, step, rho, **_exu_opts(a))))
    tau_fbl = res.sensor(model, tau_s)
    t, tau = ex.driver_torque()
    if len(t) != len(res.t) or np.max(np.abs(t - res.t)) > 1e-9 * ref.end_time:
        raise RuntimeError("the two engines' output times differ")
    sim = res.t[-1] - res.t[0]
    # t = 0 is left out: Exudyn stores no multiplier for the initial state (0), fbl the equilibrium one
    tf, te = tau_fbl[1:], tau[1:]
    peak_f, peak_e = np.max(np.abs(tf)), np.max(np.abs(te))
    diff = np.max(np.abs(te - tf)) / peak_f
    defl_f = defl_e = np.nan
    if mid is not None:
        defl_f = np.max(np.abs(res.sensor(model, mid)))
        te_, Q = ex.coordinates()
        defl_e = np.max(np.abs(mid.evaluate(model, Q, np.zeros_like(Q), np.zeros((len(te_), model.n_constraints)))))
    return dict(pattern=pattern, bodies=model.n_bodies, coords=model.n_coordinates, step=step,
                fbl=wall_fbl / sim, exu=wall_exu / sim, peak_f=peak_f, peak_e=peak_e,
                peak_rel=peak_e / peak_f - 1, diff=diff, defl_f=defl_f, defl_e=defl_e,
                it_f=res.stats.iterations / res.stats.steps, it_e=ex.iterations / max(ex.steps, 1),
                jac_f=res.stats.factorizations, jac_e=ex.jacobians)


def save_reference(path: Path, units: int, pattern: str, every: int = 5):
    """Store Exudyn's driving torque of one six-bar case as a small CSV that the tests compare fbl to."""
    study = configure(units)
    ref = Reference.from_schema(study.reference)
    step = grid_step(ref.end_time, study.integrator.step)
    built = build_sixbar(study, pattern, reference=ref)
    start = mb.equilibrium(built.model)
    ex = ExudynModel(built.model, start.q)
    ex.record([])
    ex.run(ex.settings(ref.end_time, step, study.integrator.rho_inf, rtol=1e-8, atol=1e-10, modified_newton=False))
    t, tau = ex.driver_torque()
    header = (f"# Exudyn {exu.__version__} (full Newton, index-3 generalized-alpha, rho_inf "
              f"{study.integrator.rho_inf}), thesis six-bar {pattern}, N = {units}, step {step!r} s,\n"
              f"# 0.5 s quintic quarter-turn + 0.5 s hold; every {every}th sample; from "
              f"benchmarks/exudyn_compare.py --save-reference\ntime [s],driving_torque [N m]\n")
    rows = "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(t[1::every], tau[1::every]))
    path.write_text(header + rows, encoding="utf-8")
    print(f"wrote {path} ({len(t[1::every])} samples)")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--patterns", default="RRR-RR,FFF-RR,FFF-FF", help="comma-separated patterns (default: %(default)s)")
    p.add_argument("--units", default="10,20", help="comma-separated LPM units N per link (default: %(default)s)")
    p.add_argument("--step", type=float, default=None, help="fixed step [s] (default: the study's, 7e-4)")
    p.add_argument("--rho", type=float, default=None, help="rho_inf (default: the study's, 0.8)")
    p.add_argument("--exu-rtol", type=float, default=1e-8, help="Exudyn Newton relativeTolerance (%(default)s)")
    p.add_argument("--exu-atol", type=float, default=1e-10, help="Exudyn Newton absoluteTolerance (%(default)s)")
    p.add_argument("--full-newton", action="store_true",
                   help="Exudyn full Newton, a new Jacobian every iteration (default: its modified Newton)")
    p.add_argument("--repeat", type=int, default=3, help="runs per engine and case; the fastest counts (%(default)s)")
    p.add_argument("--no-checks", action="store_true", help="skip the arm / pendulum / four-bar checks")
    p.add_argument("--save-reference", type=Path, default=None, metavar="CSV",
                   help="only write Exudyn's FFF-RR, N = 10 driving torque to CSV (the tests' second formulation)")
    a = p.parse_args(argv)
    if a.save_reference is not None:
        save_reference(a.save_reference, 10, "FFF-RR")
        return
    print(f"exudyn {exu.__version__}, threads = 1; Newton: {'full' if a.full_newton else 'modified'}, "
          f"rtol {a.exu_rtol:g}, atol {a.exu_atol:g}; EigenSparse LU; analytic Jacobians where Exudyn has them")
    if not a.no_checks:
        chk = argparse.Namespace(**vars(a))
        chk.rho = load_study(STUDY).integrator.rho_inf if a.rho is None else a.rho
        ok = [check_holding_arm(chk), check_pendulum(chk), check_fourbar(chk)]
        print("checks:", "passed" if all(ok) else f"FAILED {ok}")
    print(f"\n{'pattern':8} {'N':>3} {'bodies':>6} {'coords':>6} {'step':>9} {'fbl s/s':>8} {'exu s/s':>8} "
          f"{'exu/fbl':>7} {'it fbl':>6} {'it exu':>6} {'LU fbl':>6} {'J exu':>6} {'tau fbl':>8} {'tau exu':>8} "
          f"{'rel':>9} {'max|dtau|':>9} {'defl fbl':>8} {'defl exu':>8}")
    for units in (int(u) for u in a.units.split(",")):
        study = configure(units)
        step = study.integrator.step if a.step is None else a.step
        for pattern in a.patterns.split(","):
            r = compare_sixbar(study, pattern, step, a)
            print(f"{pattern:8} {units:3d} {r['bodies']:6d} {r['coords']:6d} {r['step']:9.3e} {r['fbl']:8.3f} "
                  f"{r['exu']:8.3f} {r['exu'] / r['fbl']:7.2f} {r['it_f']:6.2f} {r['it_e']:6.2f} {r['jac_f']:6d} "
                  f"{r['jac_e']:6d} {r['peak_f']:8.5f} {r['peak_e']:8.5f} {r['peak_rel']:9.2e} {r['diff']:9.2e} "
                  f"{r['defl_f'] * 1e6:8.3f} {r['defl_e'] * 1e6:8.3f}", flush=True)
    print("\ns/s: wall seconds per simulated second (integration only, fastest of --repeat runs);"
          "\nit: Newton iterations per step; LU fbl: factorisations; J exu: Jacobian computations;"
          "\ntau: peak |driving torque| [N m] over t > 0; rel: Exudyn peak / fbl peak - 1;"
          "\nmax|dtau|: max over t > 0 of |tau_exu - tau_fbl| / fbl peak; defl: peak |transverse"
          "\ndeflection| of coupler b's mid point from its pin-to-pin chord [um] (flexible b only).")


if __name__ == "__main__":
    main()
