"""The env step's numbers stay what they were: observations, rewards and info of fixed rollouts.

Recorded with the env code before its speed work (the servo path, physics and reward terms as
they are on the robot's path), for a fixed seed and action sequence: Walk-v0 at frame_skip 5 and
at frame_skip 3 (targets latching in the middle of an env step) with a limp servo, GaitTune-v0
with both residuals and with parameter residuals on a robot without R3. A speed-up that changes
any observation part, reward term or the physics (a target latched at another time, a different
work sum) fails here. Observations are compared per part through two checksums (sum and
index-weighted sum), so a failure names the part.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
import pytest

import spider_sim  # noqa: F401  (registers the envs)

INFO_KEYS = ("reward_forward", "reward_ctrl", "reward_energy", "reward_survive", "power_w", "work_j", "x_position",
             "y_position", "yaw")
CASES = {
    "walk": ("spider/Walk-v0", {}, 1.0),
    "walk_frame_skip_3_limp": ("spider/Walk-v0", {"frame_skip": 3, "faults": [{"servo": "L2.femur", "kind": "limp"}]}, 1.0),
    "gait_tune_both": ("spider/GaitTune-v0", {}, 0.3),
    "gait_tune_params_missing": ("spider/GaitTune-v0", {"action_mode": "params", "faults": [{"leg": "R3", "kind": "missing"}]}, 1.0),
}
STEPS = 40


def part_checksums(env, obs: np.ndarray) -> dict[str, tuple[float, float]]:
    """(sum, index-weighted sum) of each observation part."""
    out = {}
    for name, s in env.unwrapped.observation_slices().items():
        v = np.asarray(obs[s], dtype=np.float64)
        out[name] = (float(v.sum()), float(v.dot(np.arange(1, len(v) + 1))))
    return out


def rollout(env_id: str, kwargs: dict, scale: float) -> dict:
    """Reset with seed 11, then 40 steps of uniform actions in [-scale, scale] from default_rng(4)."""
    env = gym.make(env_id, **kwargs)
    obs, _ = env.reset(seed=11)
    first = part_checksums(env, obs)
    rng = np.random.default_rng(4)
    rewards = []
    for _ in range(STEPS):
        obs, reward, terminated, _, info = env.step(rng.uniform(-scale, scale, env.action_space.shape).astype(np.float32))
        rewards.append(float(reward))
        assert not terminated
    env.close()
    return {"reset": first, "rewards": rewards, "final": part_checksums(env, obs), "info": [float(info[k]) for k in INFO_KEYS]}


# recorded at commit 72f5ab0 (MuJoCo 4.2.0, NumPy 2.4.6), before the speed work on the env step
RECORDED = {
    'gait_tune_both': {
        'reset': {'body_height': (0.11, 0.11), 'body_orientation': (1.0, 1.0), 'body_linear_velocity':
            (-0.03201991812956135, -0.049512405946869883), 'body_angular_velocity': (-0.0264902853455049,
            -0.040682167647239136), 'joint_targets': (-10.995071632739702, -151.32926148635892), 'joint_positions':
            (-11.007703651388983, -151.14773990846504), 'joint_velocities': (0.016175487824593705,
            0.22746080243521255), 'foot_contacts': (4.0, 14.0), 'last_action': (0.0, 0.0), 'gait_phase': (1.0,
            1.0000000000000002), 'gait_params': (1.4500000000000002, 2.36), 'gait_targets': (-11.000112740477128,
            -151.33863865129422), 'gait_stance': (8.0, 36.0)},
        'final': {'body_height': (0.10770345389057571, 0.10770345389057571), 'body_orientation': (1.0219362964419363,
            1.0674542480121396), 'body_linear_velocity': (0.26277316208202933, 0.4492610478282878),
            'body_angular_velocity': (-0.8846625276419571, -2.1055550907079503), 'joint_targets':
            (-11.156046840309642, -154.61008952635578), 'joint_positions': (-10.842637294101461, -149.52379318570343),
            'joint_velocities': (-4.84048252204153, -103.00481345942067), 'foot_contacts': (6.0, 28.0), 'last_action':
            (-0.3517037080600858, -16.800072611309588), 'gait_phase': (-0.9789313038941985, -0.9580800194537219),
            'gait_params': (1.399143052995205, 2.4009148468077184), 'gait_targets': (-10.890460380273275,
            -151.8488440857056), 'gait_stance': (8.0, 36.0)},
        'rewards': [0.001427592420855217, -0.24002623962994352, -0.33868154244482795, -0.441370694665738, -0.5407190465640579,
            -0.7267850001355072, -0.7187077619244044, -0.6826176390848255, -0.9270390938634407, -0.45955248196022724,
            -0.540540849296909, 0.09949024784303684, -0.32874155701885566, 0.2359514900340548, 0.025269974584033683,
            0.16428715370477331, -0.10337160506794818, -0.49854627483840863, -0.5968831041122908, -0.7327458647391794,
            -0.45318015208508766, 0.12461785199398367, 0.351215882477397, 0.5153828136521645, 0.725397325987989,
            1.1970455381411016, 1.1615809113373037, 1.371074465176211, 1.2540802659142782, 1.3300739911768127,
            1.3920256737271604, 1.444349465666011, 1.4354240625859758, 1.3129985654729062, 0.852137829831644,
            0.836338624961257, 0.703802352633143, 0.9635575330706785, 0.9575366219291312, 1.0705662790892814],
        'info': [1.480321154408347, -0.03434350816750673, -0.8754113671515589, 0.5, 17.508227343031177,
            0.17508227343031177, 0.02668895211585145, 0.0033957242174521094, 0.019823183177027567],
    },
    'gait_tune_params_missing': {
        'reset': {'body_height': (0.11, 0.11), 'body_orientation': (1.0, 1.0), 'body_linear_velocity':
            (-0.03201991812956135, -0.049512405946869883), 'body_angular_velocity': (-0.0264902853455049,
            -0.040682167647239136), 'joint_targets': (-10.995071632739702, -151.32926148635892), 'joint_positions':
            (-11.007703651388983, -151.14773990846504), 'joint_velocities': (0.016175487824593705,
            0.22746080243521255), 'foot_contacts': (4.0, 14.0), 'last_action': (0.0, 0.0), 'gait_phase': (1.0,
            1.0000000000000002), 'gait_params': (1.4500000000000002, 2.36), 'gait_targets': (-11.000112740477128,
            -151.33863865129422), 'gait_stance': (8.0, 36.0)},
        'final': {'body_height': (0.10357852897981043, 0.10357852897981043), 'body_orientation': (1.0245425097373646,
            1.0259808784312343), 'body_linear_velocity': (-0.05392730303978563, -0.10946781670212323),
            'body_angular_velocity': (0.07983939777489207, -0.5923168078959404), 'joint_targets': (-9.875910665824875,
            -135.31606107618714), 'joint_positions': (-10.37622937421823, -142.28093388304103), 'joint_velocities':
            (-2.2471889228750053, -20.630104264434863), 'foot_contacts': (3.0, 17.0), 'last_action':
            (-0.12911111116409302, 2.067392259836197), 'gait_phase': (-0.9049260668783417, -0.8139949492898964),
            'gait_params': (1.3866127941012385, 2.6371814823150634), 'gait_targets': (-10.641556100862633,
            -144.72830535712623), 'gait_stance': (4.0, 18.0)},
        'rewards': [0.27825886621929485, 0.3264217463849048, 0.2514175305378109, 0.30692143765631236, 0.10246394236982614,
            -0.049250381806499544, -0.19205563779566193, -0.29736573847056147, -0.39525660627785764,
            -0.26941354083992364, -0.2951586822610437, -0.0663238506145758, -0.779689547207544, 0.2519701557121181,
            -0.12155197618050062, 0.04669150407985034, 0.14543277339549665, 0.2118712252382241, 0.30627829671783313,
            0.5707663689066222, 0.39983909939430795, 0.5181794141975385, 0.7806372481974635, 1.02309454380507,
            1.0768465341460072, 1.010669576152104, 0.9262002930045431, 0.8949649763149619, 0.5247920653481775,
            0.5724398889379272, 0.11971116911788493, -0.17162092835132225, -0.30968199044174116,
            -0.030804673870247656, -0.016842482601189035, -0.001958734392006223, -0.3707713872161007,
            0.09732170501836812, 0.04906502107287791, -0.09973250315051718],
        'info': [0.23665105441209727, -0.07684418941663397, -0.7595393681459806, 0.5, 15.190787362919611,
            0.1519078736291961, 0.019762514259508163, -0.0062721021490924804, -0.00012475390453087825],
    },
    'walk': {
        'reset': {'body_height': (0.11, 0.11), 'body_orientation': (1.0, 1.0), 'body_linear_velocity':
            (-0.03201991812956135, -0.049512405946869883), 'body_angular_velocity': (-0.0264902853455049,
            -0.040682167647239136), 'joint_targets': (-10.995071632739702, -151.32926148635892), 'joint_positions':
            (-11.007703651388983, -151.14773990846504), 'joint_velocities': (0.016175487824593705,
            0.22746080243521255), 'foot_contacts': (4.0, 14.0), 'last_action': (0.35242328153568314,
            3.434426425772373)},
        'final': {'body_height': (0.11453377826538781, 0.11453377826538781), 'body_orientation': (0.7968672908905511,
            0.2780686555330465), 'body_linear_velocity': (0.3297627850606386, 1.0868127861100092),
            'body_angular_velocity': (-1.1107291540586364, -4.577571189447154), 'joint_targets': (-9.216678863395591,
            -89.99770740221138), 'joint_positions': (-9.301304706032367, -115.3334685875208), 'joint_velocities':
            (5.3250232100855, 198.94613142540518), 'foot_contacts': (4.0, 14.0), 'last_action': (2.135517716407776,
            40.464765056967735)},
        'rewards': [-0.31321427072912456, -2.3549667026889813, -3.6944379810587513, -3.8869467623071854, -2.795094718155653,
            -1.2136908140218832, -0.5504787285024464, -1.3392811439025811, -2.1212321887017067, -0.9661073759813816,
            -1.042115758890834, -0.24908002605401425, -1.2251942888510716, -0.785195020828048, -0.8324279717546073,
            -0.6864007089518696, -2.1168955332421566, -2.6339795838623816, -3.2956966739713387, -3.2155078086435993,
            -4.002632301550861, -3.7449140844690163, -4.229293676041099, -4.186861977973243, -3.9610509410793586,
            -2.9695077387079505, -3.856437678424726, -4.501459324977266, -5.469106936846478, -4.658508591430899,
            -5.071801079338743, -4.848883728316006, -6.297945915526812, -6.859925431112144, -7.371293300866963,
            -5.981579611881427, -6.217682984689953, -4.770980801210532, -4.666950682745399, -4.4729660043752295],
        'info': [-1.1742439910999454, -0.4207679197133578, -3.377954093561926, 0.5, 67.55908187123852, 0.6755908187123852,
            -0.01309090810125561, 0.007055094381385482, -0.2646000532974404],
    },
    'walk_frame_skip_3_limp': {
        'reset': {'body_height': (0.11, 0.11), 'body_orientation': (1.0, 1.0), 'body_linear_velocity':
            (-0.03201991812956135, -0.049512405946869883), 'body_angular_velocity': (-0.0264902853455049,
            -0.040682167647239136), 'joint_targets': (-10.995071632739702, -151.32926148635892), 'joint_positions':
            (-11.007703651388983, -151.14773990846504), 'joint_velocities': (0.016175487824593705,
            0.22746080243521255), 'foot_contacts': (4.0, 14.0), 'last_action': (0.35242328153568314,
            3.434426425772373)},
        'final': {'body_height': (0.1243533766339381, 0.1243533766339381), 'body_orientation': (0.9631809372350099,
            0.8094228512274096), 'body_linear_velocity': (0.16008741760822834, 0.5912342486044682),
            'body_angular_velocity': (-1.095549627142687, -6.912125306832513), 'joint_targets': (-16.69819327236047,
            -213.4503606362066), 'joint_positions': (-10.046728353003743, -137.498387676954), 'joint_velocities':
            (-0.7918729836669014, 17.725602906503692), 'foot_contacts': (2.0, 11.0), 'last_action':
            (2.135517716407776, 40.464765056967735)},
        'rewards': [0.034097560336784405, -1.1719400905826904, -2.435865205013959, -1.6803962966372832, -1.9410726016145254,
            -0.7874086220281751, -0.3192822430448947, -1.302862435495989, -1.5835570524537559, -1.8433845868044925,
            -2.5587318493361058, -3.3076814273125166, -2.863327542230215, -3.3207109576682794, -4.571819700386785,
            -3.391586760932552, -2.5934630143652018, -3.3559010446211284, -3.81515895096772, -4.066674305310205,
            -4.7889913159807405, -5.060575656268618, -3.6817961389499354, -2.832300248351446, -3.510692062674261,
            -3.252459034496204, -4.064567969140829, -4.091357886538965, -4.840692937071269, -4.620793536859053,
            -5.678344107281187, -6.571680400997398, -6.510954150947192, -6.53929311909172, -7.1943879303627805,
            -6.335847509169476, -4.847930207494413, -4.781174977174542, -4.789159859915318, -4.294483721372928],
        'info': [-1.2944893381231846, -0.4207679197133578, -3.079226463536386, 0.5, 61.584529270727714, 0.3695071756243663,
            -0.016272893560676766, -0.012228542117867117, -0.10095786659487478],
    },
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_observations_rewards_and_info_are_the_recorded_ones(case):
    got, want = rollout(*CASES[case]), RECORDED[case]
    for when in ("reset", "final"):
        assert list(got[when]) == list(want[when])
        for part, sums in want[when].items():
            np.testing.assert_allclose(got[when][part], sums, rtol=1e-9, atol=1e-12, err_msg=f"{case}: {when} observation part {part}")
    np.testing.assert_allclose(got["rewards"], want["rewards"], rtol=1e-9, atol=1e-12, err_msg=f"{case}: rewards")
    for key, g, w in zip(INFO_KEYS, got["info"], want["info"]):
        assert g == pytest.approx(w, rel=1e-9, abs=1e-12), f"{case}: info[{key!r}]"
