"""Build the G1 MuJoCo model from the facts file (no meshes), or adopt a user's G1 MJCF.

The PD law of the G1's low-level controller lives inside MuJoCo actuators so it is evaluated
at every physics step (as the motor drivers do) and batched rollouts get it for free:
each actuator is ``force = ctrl - kp*q - kd*qdot``, clipped to the joint's effort limit,
with ``ctrl = kp*q_des + kd*dq_des + tau_ff``. ``kp``/``kd`` sit in ``actuator_biasprm`` and
are rewritten per command (see :class:`sim.g1sim.G1Sim`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from sim.g1_facts import FOOT_BODIES, G1, IMU_SITE, KEY_BODIES, ROOT_BODY, G1Facts

FLOOR_NAME = "floor"
SENSOR_QUAT = "imu_quat"
SENSOR_GYRO = "imu_gyro"
SENSOR_ACC = "imu_acc"


@dataclass(frozen=True)
class ModelOptions:
    """Physics options for the built model."""

    timestep: float = 0.002
    floor_friction: float = 1.0
    self_collision: bool = False


def _vec(text: str | list[float] | None) -> list[float] | None:
    if text is None:
        return None
    if isinstance(text, str):
        return [float(x) for x in text.split()]
    return [float(x) for x in text]


def _add_collision(body: mujoco.MjsBody, c: dict, self_collision: bool) -> None:
    g = body.add_geom()
    g.name = c.get("name", "")
    size = _vec(c["size"]) or [0.0]
    if c["type"] == "sphere":
        g.type = mujoco.mjtGeom.mjGEOM_SPHERE
        g.size = [size[0], 0.0, 0.0]
        g.pos = _vec(c.get("pos")) or [0.0, 0.0, 0.0]
    elif c["type"] == "capsule":
        g.type = mujoco.mjtGeom.mjGEOM_CAPSULE
        g.size = [size[0], 0.0, 0.0]
        g.fromto = _vec(c["fromto"])
    else:
        raise ValueError(f"unsupported collision primitive {c['type']!r} in {c.get('name')}")
    # Robot geoms collide with the floor (contype 1 vs floor conaffinity 1); self-collision
    # is off by default, as in most G1 tracking setups, and enabled with conaffinity 2.
    g.contype = 1 | (2 if self_collision else 0)
    g.conaffinity = 2 if self_collision else 0
    g.condim = 3
    g.rgba = [0.62, 0.66, 0.72, 1.0] if "foot" not in g.name else [0.25, 0.27, 0.3, 1.0]


def _add_scene(spec: mujoco.MjSpec, opts: ModelOptions) -> None:
    tex = spec.add_texture()
    tex.name = "grid"
    tex.type = mujoco.mjtTexture.mjTEXTURE_2D
    tex.builtin = mujoco.mjtBuiltin.mjBUILTIN_CHECKER
    tex.rgb1 = [0.2, 0.3, 0.4]
    tex.rgb2 = [0.1, 0.15, 0.2]
    tex.width = 512
    tex.height = 512
    sky = spec.add_texture()
    sky.name = "sky"
    sky.type = mujoco.mjtTexture.mjTEXTURE_SKYBOX
    sky.builtin = mujoco.mjtBuiltin.mjBUILTIN_GRADIENT
    sky.rgb1 = [0.4, 0.6, 0.8]
    sky.rgb2 = [0.0, 0.0, 0.0]
    sky.width = 256
    sky.height = 256
    mat = spec.add_material()
    mat.name = "grid"
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    mat.texrepeat = [8.0, 8.0]
    mat.texuniform = True
    mat.reflectance = 0.1

    floor = spec.worldbody.add_geom()
    floor.name = FLOOR_NAME
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [0.0, 0.0, 0.05]
    floor.material = "grid"
    floor.friction = [opts.floor_friction, 0.005, 0.0001]
    floor.contype = 1
    floor.conaffinity = 1

    light = spec.worldbody.add_light()
    light.name = "sun"
    light.pos = [0.0, 0.0, 4.0]
    light.dir = [0.0, 0.0, -1.0]
    light.diffuse = [0.8, 0.8, 0.8]
    light.castshadow = True
    spec.visual.headlight.ambient = [0.3, 0.3, 0.3]
    spec.visual.headlight.diffuse = [0.4, 0.4, 0.4]
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 720


def _add_body(spec: mujoco.MjSpec, parent: mujoco.MjsBody, b: dict, opts: ModelOptions):
    body = parent.add_body()
    body.name = b["name"]
    body.pos = list(b["pos"])
    body.quat = list(b["quat"])
    inert = b["inertial"]
    body.explicitinertial = True
    body.mass = float(inert["mass"])
    body.ipos = list(inert["pos"])
    body.iquat = list(inert["quat"])
    body.inertia = list(inert["diaginertia"])
    for c in b.get("collision", []):
        _add_collision(body, c, opts.self_collision)
    for s in b.get("sites") or []:
        site = body.add_site()
        site.name = s["name"]
        site.pos = list(s["pos"])
        site.size = [0.01, 0.01, 0.01]
        site.rgba = [1.0, 0.2, 0.2, 0.0]
    if b.get("freejoint"):
        fj = body.add_freejoint()
        fj.name = "root"
    return body


def _add_joint(spec: mujoco.MjSpec, body: mujoco.MjsBody, j) -> None:
    jt = body.add_joint()
    jt.name = j.name
    jt.type = mujoco.mjtJoint.mjJNT_HINGE
    jt.axis = list(j.axis)
    jt.range = list(j.range)
    jt.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    jt.armature = j.armature
    jt.damping = [j.damping, 0.0, 0.0]  # linear term only (MuJoCo 4 damping polynomial)
    jt.frictionloss = j.frictionloss


def add_pd_actuators(spec: mujoco.MjSpec, facts: G1Facts = G1) -> None:
    """One affine-bias actuator per joint, in facts order: the low-level PD with effort clip."""
    for j in facts.joints:
        a = spec.add_actuator()
        a.name = j.name.replace("_joint", "")
        a.target = j.name
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        a.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        gain = np.zeros(10)
        gain[0] = 1.0
        bias = np.zeros(10)
        bias[1] = -j.kp
        bias[2] = -j.kd
        a.gainprm = gain.tolist()
        a.biasprm = bias.tolist()
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.forcerange = [-j.effort_limit, j.effort_limit]


def _add_sensors(spec: mujoco.MjSpec) -> None:
    for name, kind in (
        (SENSOR_QUAT, mujoco.mjtSensor.mjSENS_FRAMEQUAT),
        (SENSOR_GYRO, mujoco.mjtSensor.mjSENS_GYRO),
        (SENSOR_ACC, mujoco.mjtSensor.mjSENS_ACCELEROMETER),
    ):
        s = spec.add_sensor()
        s.name = name
        s.type = kind
        s.objtype = mujoco.mjtObj.mjOBJ_SITE
        s.objname = IMU_SITE


def _add_camera(pelvis: mujoco.MjsBody) -> None:
    cam = pelvis.add_camera()
    cam.name = "track"
    cam.mode = mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM
    # three-quarter front view of a robot facing +x, following its centre of mass
    cam.pos = [2.2, -2.2, 0.6]
    cam.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    cam.alt.xyaxes = [1.0, 1.0, 0.0, -0.6, 0.6, 4.4]


def build_g1_spec(facts: G1Facts = G1, opts: ModelOptions | None = None) -> mujoco.MjSpec:
    """A complete scene: floor, light, the G1 tree with collision primitives, PD actuators,
    the pelvis IMU (orientation, gyro, accelerometer) and a tracking camera."""
    opts = opts or ModelOptions()
    spec = mujoco.MjSpec()
    spec.modelname = "g1_23dof_rgd"
    spec.option.timestep = opts.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.compiler.autolimits = True
    spec.compiler.degree = False  # the facts are in radians
    _add_scene(spec, opts)
    joints_by_body = {j.body: j for j in facts.joints}
    made: dict[str, mujoco.MjsBody] = {"world": spec.worldbody}
    for b in facts.bodies:
        parent = made[b["parent"]]
        body = _add_body(spec, parent, b, opts)
        made[b["name"]] = body
        if b["name"] in joints_by_body:
            _add_joint(spec, body, joints_by_body[b["name"]])
    _add_camera(made[ROOT_BODY])
    add_pd_actuators(spec, facts)
    _add_sensors(spec)
    key = spec.add_key()
    key.name = "home"
    key.qpos = home_qpos(facts).tolist()
    key.ctrl = (facts.kp * facts.home_q).tolist()
    return spec


def home_qpos(facts: G1Facts = G1) -> np.ndarray:
    """Free-joint root at the home height, identity orientation, joints at home."""
    return np.concatenate([[0.0, 0.0, facts.root_height_home, 1.0, 0.0, 0.0, 0.0], facts.home_q])


def lowest_point(m: mujoco.MjModel, d: mujoco.MjData, floor_geom_id: int) -> float:
    """Height of the lowest point of any robot geom (m); negative means penetration."""
    robot = np.arange(m.ngeom) != floor_geom_id
    z = d.geom_xpos[robot, 2] - m.geom_rbound[robot]
    # rbound is a bounding sphere; for capsules use the exact lowest point instead
    cap = m.geom_type[robot] == mujoco.mjtGeom.mjGEOM_CAPSULE
    if cap.any():
        ids = np.flatnonzero(robot)[cap]
        axis_z = d.geom_xmat[ids].reshape(-1, 3, 3)[:, 2, 2]
        half = m.geom_size[ids, 1]
        z[cap] = d.geom_xpos[ids, 2] - np.abs(axis_z) * half - m.geom_size[ids, 0]
    return float(z.min())


def set_pose(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    idx: ModelIndex,
    facts: G1Facts = G1,
    q: np.ndarray | None = None,
    root_pos: np.ndarray | None = None,
    root_quat: np.ndarray | None = None,
    dq: np.ndarray | None = None,
    root_lin_vel: np.ndarray | None = None,
    root_ang_vel: np.ndarray | None = None,
    ground_align: bool = False,
) -> None:
    """Reset ``d`` to home, then to the given root pose, joints and velocities (unset: home,
    at rest); ``ground_align`` lifts the robot so no geom starts below the floor. The one
    pose-setting path of ``G1Sim.reset`` and ``BatchG1Sim.reset``."""
    mujoco.mj_resetData(m, d)
    qpos = home_qpos(facts)
    d.qpos[:7] = qpos[:7]
    d.qpos[idx.qpos_adr] = qpos[7:]
    if root_pos is not None:
        d.qpos[0:3] = root_pos
    if root_quat is not None:
        d.qpos[3:7] = np.asarray(root_quat) / np.linalg.norm(root_quat)
    if q is not None:
        d.qpos[idx.qpos_adr] = q
    if root_lin_vel is not None:
        d.qvel[0:3] = root_lin_vel
    if root_ang_vel is not None:
        d.qvel[3:6] = root_ang_vel
    if dq is not None:
        d.qvel[idx.dof_adr] = dq
    mujoco.mj_forward(m, d)
    if ground_align:
        pen = -lowest_point(m, d, idx.floor_geom_id)
        if pen > 0:
            d.qpos[2] += pen
            mujoco.mj_forward(m, d)


def build_g1_model(facts: G1Facts = G1, opts: ModelOptions | None = None) -> mujoco.MjModel:
    return build_g1_spec(facts, opts).compile()


@dataclass(frozen=True)
class ModelIndex:
    """Addresses into a compiled model, resolved by name so user MJCFs map the same way."""

    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    actuator_ids: np.ndarray
    keybody_ids: np.ndarray
    foot_body_ids: np.ndarray
    root_body_id: int
    floor_geom_id: int
    sensor_quat: int
    sensor_gyro: int
    sensor_acc: int


def index_model(model: mujoco.MjModel, facts: G1Facts = G1) -> ModelIndex:
    """Resolve joints, actuators, key bodies and sensors of ``model`` by name."""

    def jid(name: str) -> int:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if i < 0:
            raise ValueError(f"model has no joint named {name!r}")
        return i

    def bid(name: str) -> int:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if i < 0:
            raise ValueError(f"model has no body named {name!r}")
        return i

    jids = [jid(n) for n in facts.joint_names]
    act_ids = []
    for n, j in zip(facts.joint_names, jids, strict=True):
        matches = [a for a in range(model.nu) if model.actuator_trnid[a, 0] == j]
        if len(matches) != 1:
            raise ValueError(f"joint {n!r} needs exactly one actuator, found {len(matches)}")
        act_ids.append(matches[0])

    def sensor_adr(name: str) -> int:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
        if i < 0:
            raise ValueError(f"model has no sensor named {name!r}")
        return int(model.sensor_adr[i])

    return ModelIndex(
        qpos_adr=np.array([model.jnt_qposadr[j] for j in jids]),
        dof_adr=np.array([model.jnt_dofadr[j] for j in jids]),
        actuator_ids=np.array(act_ids),
        keybody_ids=np.array([bid(n) for n in KEY_BODIES]),
        foot_body_ids=np.array([bid(n) for n in FOOT_BODIES]),
        root_body_id=bid(ROOT_BODY),
        floor_geom_id=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_NAME),
        sensor_quat=sensor_adr(SENSOR_QUAT),
        sensor_gyro=sensor_adr(SENSOR_GYRO),
        sensor_acc=sensor_adr(SENSOR_ACC),
    )


def load_robot_xml(path: str | Path, facts: G1Facts = G1, opts: ModelOptions | None = None):
    """Adopt another G1 MJCF: joints are mapped by name; its actuators are replaced by the
    rgd PD actuators, and the IMU sensors and a floor are added where missing."""
    opts = opts or ModelOptions()
    spec = mujoco.MjSpec.from_file(str(path))
    spec.option.timestep = opts.timestep
    names = {j.name for j in spec.joints}
    missing = [n for n in facts.joint_names if n not in names]
    if missing:
        raise ValueError(f"{path}: MJCF lacks G1 joints {missing}")
    for a in list(spec.actuators):
        spec.delete(a)
    for k in list(spec.keys):
        spec.delete(k)
    add_pd_actuators(spec, facts)
    if not any(s.name == IMU_SITE for s in spec.sites):
        pelvis = spec.body(ROOT_BODY)
        if pelvis is None:
            raise ValueError(f"{path}: MJCF has no body named {ROOT_BODY!r}")
        site = pelvis.add_site()
        site.name = IMU_SITE
    sensor_names = {s.name for s in spec.sensors}
    if SENSOR_QUAT not in sensor_names:
        _add_sensors(spec)
    if not any(g.name == FLOOR_NAME for g in spec.geoms):
        _add_scene(spec, opts)
    return spec.compile()
