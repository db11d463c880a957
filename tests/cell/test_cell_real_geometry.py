"""The exact cell check on real arm URDFs (example-robot-data) against pinocchio + coal.

For each arm, a robot file with a floor plane at the base (clearance 0.02 m) and
``use_collision_geometry = true`` with the arm's SRDF is loaded by optdesign; its verdict
(``cell.violations`` / ``cell.feasible``) on random poses is compared with a computation
written here from pinocchio and coal alone: the URDF's collision pairs (all of them, minus
the SRDF's, minus pairs on one body or on a parent and child body), each pair checked with
``coal.collide`` with contacts; every shape that moves with the arm against the floor as a
coal ``Halfspace`` (``coal.collide``, the contact's depth), but the shapes on the first
body when the first joint turns about the floor's normal (they sit on the floor by
construction); the joint origins, the tip frame and the marker against the floor
(the capsules of radius 0). A 20-pose plan designed in that cell has no pose that this
computation finds violating. UR10 and Z1 run by default (the plan: UR10), the other arms with ``OPTDESIGN_SLOW_TESTS=1``.
"""

from __future__ import annotations

import os
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")
coal = pytest.importorskip("coal")

import optdesign  # noqa: E402
from optdesign import load_robot  # noqa: E402


def _share() -> Path | None:
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        return None
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    return share if (share / "example-robot-data" / "robots").is_dir() else None


SHARE = _share()
if SHARE is None:
    pytest.skip("example-robot-data is not installed", allow_module_level=True)
ROBOTS = SHARE / "example-robot-data" / "robots"

#: name -> (URDF, SRDF, base link, tip link): the arms the bench's rows use too (file paths only;
#: every computation below is this test's own).
from optdesign.bench.cells_real import ARMS  # noqa: E402
FAST = ("ur10", "z1")
SLOW = pytest.mark.skipif(not os.environ.get("OPTDESIGN_SLOW_TESTS"),
                          reason="slow: set OPTDESIGN_SLOW_TESTS=1 to run every arm")
MARKER = np.array([0.05, 0.02, 0.03])
CLEARANCE = 0.02
#: The robot's base in the cell: turned and lifted, so that the URDF root is not the cell frame.
BASE_XYZ, BASE_RPY_DEG = np.array([0.3, -0.2, 0.5]), np.array([0.0, 0.0, 30.0])


def _arms(fast=FAST):  # noqa: ANN001, ANN202
    return [pytest.param(n, id=n, marks=() if n in fast else (SLOW,)) for n in ARMS]


def _robot_file(tmp_path: Path, name: str) -> Path:
    urdf, srdf, base, tip = ARMS[name]
    path = tmp_path / f"{name}.toml"
    path.write_text(
        f'[robot]\nname = "{name}"\nkind = "urdf"\nurdf = "{ROBOTS / urdf}"\nbase_link = "{base}"\n'
        f'tip_link = "{tip}"\nbase_xyz_m = {BASE_XYZ.tolist()}\nbase_rpy_deg = {BASE_RPY_DEG.tolist()}\n\n'
        f'[measurement]\nkind = "position"\nmarkers_m = [{MARKER.tolist()}]\nnoise_std_m = 5e-5\n\n'
        f'[parameters]\nbase = true\ntool = true\nidentifiable = true\n\n'
        f'[[constraints.plane]]\nname = "floor"\npoint_m = {BASE_XYZ.tolist()}\nnormal = [0, 0, 1]\n'
        f'clearance_m = {CLEARANCE}\n\n'
        f'[constraints.self_collision]\nuse_collision_geometry = true\nskip_adjacent = 1\n'
        f'srdf = "{ROBOTS / srdf}"\n')
    return path


class Reference:
    """The independent check: pinocchio's kinematics and coal's queries, nothing of optdesign."""

    def __init__(self, name: str, joint_names: tuple[str, ...]) -> None:
        urdf, srdf, base, tip = ARMS[name]
        self.model = pin.buildModelFromUrdf(str(ROBOTS / urdf))
        self.geom = pin.buildGeomFromUrdf(self.model, str(ROBOTS / urdf), pin.GeometryType.COLLISION,
                                          package_dirs=[str(SHARE)])
        self.data = self.model.createData()
        self.gdata = pin.GeometryData(self.geom)
        g = self.geom
        g.addAllCollisionPairs()
        pin.removeCollisionPairs(self.model, g, str(ROBOTS / srdf))
        parents = self.model.parents
        self.pairs = []
        for cp in g.collisionPairs:
            a, b = g.geometryObjects[cp.first].parentJoint, g.geometryObjects[cp.second].parentJoint
            if a != b and parents[a] != b and parents[b] != a:
                self.pairs.append((int(cp.first), int(cp.second)))
        self.jids = [self.model.getJointId(n) for n in joint_names]
        self.fbase, self.ftip = self.model.getFrameId(base), self.model.getFrameId(tip)
        # the cell frame: the base placement of the robot file times the URDF base link's inverse
        pin.forwardKinematics(self.model, self.data, pin.neutral(self.model))
        pin.updateFramePlacements(self.model, self.data)
        place = pin.SE3(pin.rpy.rpyToMatrix(*np.radians(BASE_RPY_DEG)), BASE_XYZ)
        self.cell_from_world = place * self.data.oMf[self.fbase].inverse()
        # the floor as coal's obstacle {x: n . x <= d} in the URDF's frame, raised by the clearance
        n_cell = np.array([0.0, 0.0, 1.0])
        R, t = self.cell_from_world.rotation, self.cell_from_world.translation
        self.n_world = R.T @ n_cell
        self.floor = coal.Halfspace(self.n_world, float(n_cell @ BASE_XYZ + CLEARANCE - n_cell @ t))
        first = self.jids[0]
        first_axis_up = abs(abs(self._axis(first) @ self.n_world) - 1.0) < 1e-9
        self.on_floor_shapes = []
        for k, o in enumerate(g.geometryObjects):
            movers = [j for j in self.jids if j in list(self.model.supports[o.parentJoint])]
            if movers and not (movers == [first] and first_axis_up):
                self.on_floor_shapes.append(k)

    def _axis(self, jid: int) -> np.ndarray:
        """The world axis of revolute joint ``jid`` at the neutral pose (finite rotation)."""
        q0 = pin.neutral(self.model)
        dq = np.zeros(self.model.nv)
        dq[self.model.joints[jid].idx_v] = 1e-3
        pin.forwardKinematics(self.model, self.data, q0)
        R0 = self.data.oMi[jid].rotation.copy()
        pin.forwardKinematics(self.model, self.data, pin.integrate(self.model, q0, dq))
        w = pin.log3(self.data.oMi[jid].rotation @ R0.T)
        return w / np.linalg.norm(w)

    def q(self, row: np.ndarray) -> np.ndarray:
        x = pin.neutral(self.model)
        for jid, v in zip(self.jids, row):
            j = self.model.joints[jid]
            if j.nq == 2:
                x[j.idx_q], x[j.idx_q + 1] = np.cos(v), np.sin(v)
            else:
                x[j.idx_q] = v
        return x

    def check(self, row: np.ndarray) -> tuple[bool, float, bool]:
        """(self-collision, deepest shape or point below the floor's clearance (m, <= 0 if clear),
        whether some pose is within a micrometre of the floor's clearance)."""
        x = self.q(row)
        pin.forwardKinematics(self.model, self.data, x)
        pin.updateFramePlacements(self.model, self.data)
        pin.updateGeometryPlacements(self.model, self.data, self.geom, self.gdata)
        objs, oMg = self.geom.geometryObjects, self.gdata.oMg

        def tf(k: int):  # noqa: ANN202
            return coal.Transform3s(oMg[k].rotation, oMg[k].translation)

        def collide(a, ta, b, tb, contacts=64):  # noqa: ANN001, ANN202
            req = coal.CollisionRequest()
            req.enable_contact, req.num_max_contacts = True, contacts
            res = coal.CollisionResult()
            hit = coal.collide(a, ta, b, tb, req, res) > 0
            return hit, max((-c.penetration_depth for c in res.getContacts()), default=0.0)

        selfhit = any(collide(objs[a].geometry, tf(a), objs[b].geometry, tf(b))[0] for a, b in self.pairs)
        depth = -np.inf
        for k in self.on_floor_shapes:
            # every triangle's contact: the deepest is among them
            hit, d = collide(objs[k].geometry, tf(k), self.floor, coal.Transform3s(), 10 ** 6)
            if hit:
                depth = max(depth, d)
        # the joint origins, the tip and the marker: capsules of radius 0 in the cell
        pts = [self.data.oMi[j].translation for j in self.jids] + [self.data.oMf[self.ftip].translation,
                                                                     self.data.oMf[self.ftip].act(MARKER)]
        below = max(float(self.floor.d - self.n_world @ p) for p in pts)
        worst = max(depth, below)
        return selfhit, worst, abs(worst) < 1e-6


@pytest.mark.parametrize("name", _arms())
def test_exact_verdict_equals_pinocchio_and_coal(name: str, tmp_path: Path) -> None:
    model = load_robot(_robot_file(tmp_path, name))
    ref = Reference(name, model.joint_names)
    assert ref.pairs and ref.on_floor_shapes
    assert model.cell.self_collision.meshes.n_pairs == len(ref.pairs)
    q = model.random_poses(300, np.random.default_rng(3))
    v = model.cell.violations(model, q)
    floor = v.amounts[:, v.names.index("floor")]
    selfc = v.amounts[:, v.names.index("self_collision")]
    checks = [ref.check(row) for row in q]
    want_self = np.array([c[0] for c in checks])
    want_floor = np.array([c[1] for c in checks])
    edge = np.array([c[2] for c in checks])
    assert not edge.any()  # no pose on the boundary, where a micrometre decides
    np.testing.assert_array_equal(selfc > 0, want_self)
    np.testing.assert_array_equal(floor > 0, want_floor > 0)
    np.testing.assert_allclose(floor[want_floor > 0], want_floor[want_floor > 0], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(model.cell.feasible(model, q), ~want_self & ~(want_floor > 0))
    # the comparison is not vacuous: both kinds of violation occur, and feasible poses too
    assert want_self.any() and (want_floor > 0).any() and (~want_self & ~(want_floor > 0)).any()


@pytest.mark.parametrize("name", _arms(fast=("ur10",)))
def test_designed_plan_is_feasible_by_pinocchio_and_coal(name: str, tmp_path: Path) -> None:
    model = load_robot(_robot_file(tmp_path, name))
    ref = Reference(name, model.joint_names)
    res = optdesign.design(model, 20, method="exchange", seed=0, n_candidates=500)
    assert res.plan.q.shape == (20, model.n_joints)
    bad = [k for k, row in enumerate(res.plan.q) if (lambda c: c[0] or c[1] > 0)(ref.check(row))]
    assert bad == []


def test_a_copied_urdf_finds_example_robot_data_s_meshes(tmp_path: Path, monkeypatch) -> None:
    """``package://example-robot-data/...`` meshes of a URDF copied elsewhere, without ROS_PACKAGE_PATH."""
    from optdesign.cell.collision import UrdfCollision

    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    urdf = tmp_path / "ur10.urdf"
    urdf.write_text((ROBOTS / ARMS["ur10"][0]).read_text())
    col = UrdfCollision(urdf=urdf, srdf=None, skip_adjacent=1, joint_names=("shoulder_pan_joint",))
    names = [o.name for o in Reference("ur10", ("shoulder_pan_joint",)).geom.geometryObjects]
    assert col.n_pairs > 0 and [o.name for o in col._build()["geom"].geometryObjects] == names


def _coal_floor_gaps(ref: Reference, row: np.ndarray) -> tuple[float, float]:
    """(smallest coal distance of a shape to the floor's clearance, of a joint origin, the tip or
    the marker): both >= 0 exactly when the pose keeps the floor's clearance."""
    pin.forwardKinematics(ref.model, ref.data, ref.q(row))
    pin.updateFramePlacements(ref.model, ref.data)
    pin.updateGeometryPlacements(ref.model, ref.data, ref.geom, ref.gdata)
    objs, oMg = ref.geom.geometryObjects, ref.gdata.oMg
    shapes = min(coal.distance(objs[k].geometry, coal.Transform3s(oMg[k].rotation, oMg[k].translation),
                               ref.floor, coal.Transform3s(), coal.DistanceRequest(), coal.DistanceResult())
                 for k in ref.on_floor_shapes)
    pts = [ref.data.oMi[j].translation for j in ref.jids] + [ref.data.oMf[ref.ftip].translation,
                                                               ref.data.oMf[ref.ftip].act(MARKER)]
    return float(shapes), min(float(ref.n_world @ p - ref.floor.d) for p in pts)


@pytest.mark.parametrize("name", _arms(fast=("ur10",)))
def test_nlp_floor_rows_are_conservative_and_close_by_coal(name: str, tmp_path: Path) -> None:
    """The NLP's floor rows (the URDF shapes besides the capsules): a pose they accept keeps the
    floor's clearance by coal's distance, and a pose coal finds clear by more than the rows'
    cover (COVER) they accept."""
    ca = pytest.importorskip("casadi")
    from optdesign.cell.shape_rows import COVER
    from optdesign.cell.smooth import constraint_rows

    model = load_robot(_robot_file(tmp_path, name))
    ref = Reference(name, model.joint_names)
    x = ca.SX.sym("q", model.n_joints)
    rows = [r for r in constraint_rows(model.cell, model, x) if r[0] == "floor"]
    assert len(rows) > len(ref.on_floor_shapes)  # the shapes have rows, not only the capsules
    fn = ca.Function("g", [x], [ca.vertcat(*[e for _, e, _, _ in rows])])
    q = model.random_poses(200, np.random.default_rng(4))
    accepted = np.all(np.array(fn.map(q.shape[0])(q.T)).T >= -1e-9, axis=1)
    gaps = np.array([_coal_floor_gaps(ref, row) for row in q])
    clear = np.all(gaps >= -1e-6, axis=1)
    assert not np.any(accepted & ~clear)
    well_clear = (gaps[:, 0] >= COVER + 1e-6) & (gaps[:, 1] >= 1e-6)
    assert np.all(accepted[well_clear])
    assert well_clear.sum() > 40 and (~clear).sum() > 15  # neither side is vacuous


#: Keep-out volumes in the cell's frame around the arm's base (a fixture box, a column).
BOX_LO, BOX_HI = BASE_XYZ + [0.25, 0.1, -0.1], BASE_XYZ + [0.75, 0.6, 0.35]
CYL_BASE, CYL_R, CYL_LEN = BASE_XYZ + [-0.55, -0.1, -0.3], 0.15, 1.2
KEEP_CLEAR = 0.01


def _keepout_file(tmp_path: Path, name: str) -> Path:
    path = _robot_file(tmp_path, name)
    path.write_text(path.read_text() + (
        f'\n[[constraints.box]]\nname = "fixture"\nmin_m = {BOX_LO.tolist()}\nmax_m = {BOX_HI.tolist()}\n'
        f'clearance_m = {KEEP_CLEAR}\n\n[[constraints.cylinder]]\nname = "column"\nbase_m = {CYL_BASE.tolist()}\n'
        f'axis = [0, 0, 1]\nradius_m = {CYL_R}\nlength_m = {CYL_LEN}\nclearance_m = {KEEP_CLEAR}\n'))
    return path


def _coal_keepout_gaps(ref: Reference, row: np.ndarray, shapes: list[int]) -> np.ndarray:
    """(2, S): coal's distance minus the clearance of each shape to the box and to the cylinder,
    the volumes placed in the URDF's frame; -inf where coal's collide finds them touching."""
    pin.updateGeometryPlacements(ref.model, ref.data, ref.geom, ref.gdata, ref.q(row))
    back = ref.cell_from_world.inverse()
    vols = [(coal.Box(*(BOX_HI - BOX_LO)), pin.SE3(np.eye(3), (BOX_LO + BOX_HI) / 2)),
            (coal.Cylinder(CYL_R, CYL_LEN), pin.SE3(np.eye(3), CYL_BASE + [0, 0, CYL_LEN / 2]))]
    out = np.empty((2, len(shapes)))
    for v, (geo, M) in enumerate(vols):
        W = back * M
        tv = coal.Transform3s(W.rotation, W.translation)
        for i, k in enumerate(shapes):
            o, P = ref.geom.geometryObjects[k], ref.gdata.oMg[k]
            ts = coal.Transform3s(P.rotation, P.translation)
            if coal.collide(o.geometry, ts, geo, tv, coal.CollisionRequest(), coal.CollisionResult()):
                out[v, i] = -np.inf
            else:
                out[v, i] = coal.distance(o.geometry, ts, geo, tv, coal.DistanceRequest(),
                                          coal.DistanceResult()) - KEEP_CLEAR
    return out


@pytest.mark.parametrize("name", _arms(fast=("ur10",)))
def test_shapes_against_keepouts_equal_coal(name: str, tmp_path: Path) -> None:
    """The URDF shapes against a keep-out box and cylinder: the exact check's verdict and gaps are
    coal's own on the shapes placed by pinocchio; the NLP's rows accept no pose coal rejects."""
    ca = pytest.importorskip("casadi")
    from optdesign.cell.shape_keepout import SLACK
    from optdesign.cell.smooth import constraint_rows

    model = load_robot(_keepout_file(tmp_path, name))
    cell, meshes = model.cell, model.cell.self_collision.meshes
    ref = Reference(name, model.joint_names)
    moving = meshes.moving_indices  # the shapes any arm joint moves (the mount's too)
    assert [ref.geom.geometryObjects[k].name for k in moving] == list(meshes.shape_names)
    q = model.random_poses(100, np.random.default_rng(6))
    ours = np.stack(cell.shape_keepout_gaps(model, q), axis=1)  # (m, 2, S)
    want = np.array([_coal_keepout_gaps(ref, row, moving) for row in q])
    hit = np.isinf(want)
    assert np.array_equal(ours <= 0, want <= 0)
    near = ~hit & (ours <= SLACK)  # coal was asked: its distance; else a lower bound of it
    np.testing.assert_allclose(ours[near], want[near], rtol=0, atol=1e-6)
    assert np.all(ours[~hit & ~near] <= want[~hit & ~near] + 1e-6)  # coal's GJK to ~1e-7 m
    # the cell's columns take the worse of the capsules and the shapes
    v = cell.violations(model, q)
    for j, vol in enumerate(("fixture", "column")):
        assert np.all(v.amounts[:, v.names.index(vol)] >= -ours[:, j].min(axis=1) - 1e-12)
    assert np.array_equal(cell.feasible(model, q), v.feasible)
    # the NLP's keep-out rows are conservative against coal's verdict
    x = ca.SX.sym("q", model.n_joints)
    rows = [r for r in constraint_rows(cell, model, x) if r[0] in ("fixture", "column")]
    fn = ca.Function("g", [x], [ca.vertcat(*[e for _, e, _, _ in rows])])
    lbg = np.array([r[2] for r in rows])
    accepted = np.all(np.array(fn.map(q.shape[0])(q.T)).T >= lbg - 1e-9, axis=1)
    shapes_clear = np.all(want > 0, axis=(1, 2))
    assert not np.any(accepted & ~shapes_clear)
    assert hit.any() and (~shapes_clear).sum() > 10 and accepted.sum() > 20  # neither side vacuous
