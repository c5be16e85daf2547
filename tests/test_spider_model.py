"""The MuJoCo spider agrees with the robot description and the kinematic model (spider_sim/spider_model.py)."""

import importlib.util

import mujoco
import numpy as np
import pytest

from gait.kinematics import foot_positions
from spider.robot.description import load_description
from spider.paths import MODELS_DIR, ROOT
from spider_sim.scene import build_scene
from spider_sim.spider_model import ROBOT_GEOM_GROUP, build_spider_spec


@pytest.fixture(scope="module")
def desc():
    return load_description()


def _export_module():
    spec = importlib.util.spec_from_file_location("export_mjcf", ROOT / "scripts" / "export_mjcf.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _feet_in_body_frame(model, data, body_id, site_ids):
    mujoco.mj_kinematics(model, data)
    rot = data.xmat[body_id].reshape(3, 3)
    return (data.site_xpos[site_ids] - data.xpos[body_id]) @ rot  # (8, 3) R^T (p - o) row-wise


@pytest.mark.parametrize("source", ["scene", "exported_xml"])
def test_kinematic_feet_equal_mujoco_foot_sites_for_random_joint_angles(desc, source):
    if source == "scene":  # the model the sim runs, attached with prefix at a spawn pose
        model, ids = build_scene(desc, None)
        body, sites, qadr = ids.body, ids.foot_site, ids.joint_qpos
    else:  # the file users get
        model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "spider.xml"))
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "body")
        sites = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"foot_{leg}") for leg in desc.leg_names])
        qadr = np.array([model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{leg}_{j}")]
                         for leg in desc.leg_names for j in ("coxa", "femur", "tibia")]).reshape(8, 3)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(7)
    geom = desc.geometry()
    # a tilted, displaced body too: the comparison is in the body frame
    data.qpos[0:7] = [0.3, -0.2, 0.4, *(np.array([0.9, 0.1, -0.2, 0.3]) / np.linalg.norm([0.9, 0.1, -0.2, 0.3]))]
    worst = 0.0
    for _ in range(100):
        q = rng.uniform(desc.joint_lower_rad, desc.joint_upper_rad)  # (8, 3)
        data.qpos[qadr] = q
        feet = _feet_in_body_frame(model, data, body, sites)
        worst = max(worst, float(np.abs(feet - foot_positions(geom, q)).max()))
    assert worst <= 1e-6, f"kinematics and MuJoCo differ by {worst} m"


def test_committed_mjcf_equals_what_the_export_script_generates_now():
    assert (MODELS_DIR / "spider.xml").read_text() == _export_module().spider_mjcf(), (
        "models/spider.xml is stale: run .venv/bin/python scripts/export_mjcf.py"
    )


def test_servos_are_torque_and_speed_limited_at_the_datasheet_figures(desc):
    model = build_spider_spec(desc).compile()
    assert model.nu == 24 and model.opt.timestep == pytest.approx(0.002)
    np.testing.assert_allclose(model.actuator_forcerange, np.tile([-desc.servo.stall_torque_nm, desc.servo.stall_torque_nm], (24, 1)))
    np.testing.assert_allclose(model.actuator_dynprm[:, 1], desc.servo.no_load_speed_rad_s)  # pid slewmax
    np.testing.assert_allclose(model.actuator_biasprm[:, 1], -desc.servo.position_gain_nm_per_rad)
    np.testing.assert_allclose(model.jnt_range[1:], np.stack([desc.joint_lower_rad.ravel(), desc.joint_upper_rad.ravel()], 1))


def test_masses_add_up_to_the_description_total(desc):
    model = build_spider_spec(desc).compile()
    assert model.body_mass.sum() == pytest.approx(desc.total_mass_kg, abs=1e-9)
    assert np.all(model.body_inertia[1:] > 0)


def test_robot_geoms_are_outside_the_lidar_group_and_only_feet_body_and_lidar_collide(desc):
    model = build_spider_spec(desc).compile()
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) for i in range(model.ngeom)]
    assert np.all(model.geom_group >= ROBOT_GEOM_GROUP)
    colliding = {n for n, t, a in zip(names, model.geom_contype, model.geom_conaffinity) if t or a}
    assert colliding == {"body", "lidar"} | {f"foot_{leg}" for leg in desc.leg_names}
    # robot geoms never collide with each other (contype & conaffinity is empty both ways)
    assert not np.any(model.geom_contype[:, None] & model.geom_conaffinity[None, :])


def test_the_lidar_site_sits_at_the_description_mount_on_top_of_the_body(desc):
    model, ids = build_scene(desc, None)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    rot = data.xmat[ids.body].reshape(3, 3)
    np.testing.assert_allclose((data.site_xpos[ids.lidar_site] - data.xpos[ids.body]) @ rot, desc.lidar.mount_m, atol=1e-12)
    assert desc.lidar.mount_m[2] > desc.body_size_m[2] / 2
