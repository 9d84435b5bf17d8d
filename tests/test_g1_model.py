"""The G1 model built from the facts: joints, mass, home pose, sensors, actuators."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from sim.g1_facts import G1, JOINT_ORDER, KEY_BODIES, facts_from_dict, packaged_facts_path
from sim.g1_model import build_g1_model, build_g1_spec, index_model


@pytest.fixture(scope="module")
def model():
    return build_g1_model()


def test_packaged_facts_equal_shared(shared_dir):
    shared = json.loads((shared_dir / "robot" / "g1_23dof.json").read_text())
    assert json.loads(packaged_facts_path().read_text()) == shared


def test_joint_order_and_count(model):
    assert len(JOINT_ORDER) == 23
    assert model.nu == 23
    idx = index_model(model)
    names = [
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, int(j))
        for j in model.actuator_trnid[idx.actuator_ids, 0]
    ]
    assert names == list(JOINT_ORDER)
    # actuators are created in facts order, so actuator i drives joint_order[i]
    assert list(idx.actuator_ids) == list(range(23))


def test_total_mass(model):
    assert abs(model.body_subtreemass[1] - 34.1) < 0.5
    assert abs(model.body_subtreemass[1] - G1.total_mass) < 1e-3


def test_home_pelvis_height(model):
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, 0)
    mujoco.mj_forward(model, d)
    assert abs(d.qpos[2] - 0.79) < 0.01
    idx = index_model(model)
    np.testing.assert_allclose(d.qpos[idx.qpos_adr], G1.home_q)


def test_joint_properties_from_facts(model):
    idx = index_model(model)
    for i, j in enumerate(G1.joints):
        jid = model.actuator_trnid[idx.actuator_ids[i], 0]
        np.testing.assert_allclose(model.jnt_range[jid], j.range)
        dof = model.jnt_dofadr[jid]
        assert model.dof_armature[dof] == pytest.approx(j.armature)
        assert model.dof_damping[dof] == pytest.approx(j.damping)
        assert model.dof_frictionloss[dof] == pytest.approx(j.frictionloss)
        a = idx.actuator_ids[i]
        np.testing.assert_allclose(model.actuator_forcerange[a], [-j.effort_limit, j.effort_limit])
        assert model.actuator_biasprm[a, 1] == pytest.approx(-j.kp)
        assert model.actuator_biasprm[a, 2] == pytest.approx(-j.kd)


def test_gain_rule_holds():
    w = 2 * np.pi * 10.0
    for j in G1.joints:
        assert j.kp == pytest.approx(j.armature * w**2)
        assert j.kd == pytest.approx(2 * 2.0 * j.armature * w)


def test_collision_primitives_and_sensors(model):
    spec = build_g1_spec()
    foot = [g for g in spec.geoms if "foot" in g.name]
    assert len(foot) == 14  # 7 capsules per foot
    for name in ("imu_quat", "imu_gyro", "imu_acc"):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name) >= 0
    idx = index_model(model)
    assert len(idx.keybody_ids) == len(KEY_BODIES) == 12


def test_facts_reorder_by_joint_order():
    raw = json.loads(packaged_facts_path().read_text())
    raw["joints"] = list(reversed(raw["joints"]))
    assert facts_from_dict(raw).joint_names == JOINT_ORDER


def test_other_mjcf_maps_joints_by_name(tmp_path):
    """A user MJCF: same joints, other actuators and element order -> mapped by name."""
    from sim.g1_model import load_robot_xml

    spec = build_g1_spec()
    xml = tmp_path / "g1.xml"
    xml.write_text(spec.to_xml())
    m = load_robot_xml(xml)
    idx = index_model(m)
    assert m.nu == 23
    names = [
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, int(m.actuator_trnid[a, 0]))
        for a in idx.actuator_ids
    ]
    assert names == list(JOINT_ORDER)


def test_mjcf_missing_joint_refused(tmp_path):
    from sim.g1_model import load_robot_xml

    xml = tmp_path / "bad.xml"
    xml.write_text(
        "<mujoco><worldbody><body name='pelvis'><freejoint/>"
        "<geom size='0.1'/></body></worldbody></mujoco>"
    )
    with pytest.raises(ValueError, match="lacks G1 joints"):
        load_robot_xml(xml)
