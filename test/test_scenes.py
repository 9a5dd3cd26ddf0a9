"""Tests of the scene files, models and task context (pybullet DIRECT without the robot: fast)."""
import numpy as np
import pybullet as pb
import pytest

from manip_learning_ros.robot import scenes


@pytest.fixture()
def client():
    cid = pb.connect(pb.DIRECT)
    pb.setGravity(0, 0, -9.81, physicsClientId=cid)
    pb.setTimeStep(1 / 240, physicsClientId=cid)
    yield cid
    pb.disconnect(physicsClientId=cid)


def test_shipped_scenes_present():
    assert {'empty', 'table_bowl', 'knife_fragile', 'microwave', 'pick_place'} <= set(scenes.scene_names())


@pytest.mark.parametrize('name', ['empty', 'table_bowl', 'knife_fragile', 'microwave', 'pick_place'])
def test_scene_builds_and_objects_rest(client, name):
    scene = scenes.Scene(scenes.load_scene_spec(name), client)
    start = {n: scene.object_pose(n)[0] for n in scene.objects}
    for _ in range(240):
        pb.stepSimulation(physicsClientId=client)
    for n, p0 in start.items():
        assert np.linalg.norm(scene.object_pose(n)[0] - p0) < 3e-3, f'{n} moved on its own'
    if scene.table is not None:
        top = scene.table_ids[0]
        assert pb.getAABB(top, physicsClientId=client)[1][2] == pytest.approx(scene.table['surface_z'], abs=1e-6)
        assert pb.getNumJoints(top, physicsClientId=client) == 4  # the legs are links of the top's body
        for leg in range(4):
            lo, hi = pb.getAABB(top, leg, physicsClientId=client)
            assert lo[2] == pytest.approx(scene.spec['floor_z']) and hi[2] == pytest.approx(
                scene.table['surface_z'] - scene.table['thickness'])
        assert scene.body_name(top) == 'table' and scene.body_name(scene.floor_id) == 'floor'
    scene.remove()


def test_table_borders_configurable(client):
    spec = scenes.load_scene_spec('table_bowl', {'table': {'surface_z': -0.05, 'y_left': 0.6, 'y_right': -0.2}})
    scene = scenes.Scene(spec, client)
    lo, hi = pb.getAABB(scene.table_ids[0], physicsClientId=client)
    assert hi[1] == pytest.approx(0.6) and lo[1] == pytest.approx(-0.2) and hi[2] == pytest.approx(-0.05)
    assert scene.object_pose('cube')[0][2] == pytest.approx(-0.05)  # objects without z rest on the top


def test_table_reachable_region_and_heights():
    spec = scenes.load_scene_spec('table_bowl')
    table = spec['table']
    assert -0.1 <= table['surface_z'] <= 0.0
    assert table['x_min'] <= 0.5 and table['x_max'] >= 0.9 and table['y_right'] <= -0.2 and table['y_left'] >= 0.6


def test_microwave_model(client):
    spec = scenes.load_scene_spec('microwave', {'objects': {'microwave': {'position': [0.9, 0.3, 0.1], 'yaw': 0.5}}})
    scene = scenes.Scene(spec, client)
    mw = scene.objects['microwave']
    assert mw.link_names[-1] == 'microwave_body' and mw.link_names[mw.grasp_link] == 'handle'
    info = pb.getJointInfo(mw.body_id, mw.joints['door_hinge'], physicsClientId=client)
    assert info[2] == pb.JOINT_REVOLUTE and info[8] == 0.0 and info[9] == pytest.approx(1.9)
    assert scene.joint_position('microwave', 'door_hinge') == 0.0
    pos, quat = scene.object_pose('microwave')
    assert np.allclose(pos, [0.9, 0.3, 0.1], atol=1e-6)
    assert pb.getEulerFromQuaternion(quat.tolist())[2] == pytest.approx(0.5, abs=1e-6)
    h_closed = scene.link_pose('microwave', 'handle')[0]
    pb.resetJointState(mw.body_id, mw.joints['door_hinge'], 0.8, physicsClientId=client)
    h_open = scene.link_pose('microwave', 'handle')[0]
    forward = np.array([np.cos(0.5), np.sin(0.5), 0.0])  # into the oven
    assert np.dot(h_open - h_closed, forward) < -0.1  # opening brings the handle towards the robot
    assert scene.task_context()['objects']['microwave']['joints']['door_hinge'] == pytest.approx(0.8)
    scene.reset()
    assert scene.joint_position('microwave', 'door_hinge') == 0.0


def test_door_friction_keeps_angle(client):
    scene = scenes.Scene(scenes.load_scene_spec('microwave'), client)
    mw = scene.objects['microwave']
    pb.resetJointState(mw.body_id, mw.joints['door_hinge'], 0.6, physicsClientId=client)
    for _ in range(240):
        pb.stepSimulation(physicsClientId=client)
    assert scene.joint_position('microwave', 'door_hinge') == pytest.approx(0.6, abs=1e-3)


def test_task_context_noise_is_seeded(client):
    scene = scenes.Scene(scenes.load_scene_spec('pick_place'), client)
    exact = scene.task_context()
    assert np.allclose(exact['objects']['bottle']['position'], scene.object_pose('bottle')[0])
    a = scene.task_context(position_std=0.01, yaw_std=0.05, seed=7)
    b = scene.task_context(position_std=0.01, yaw_std=0.05, seed=7)
    c = scene.task_context(position_std=0.01, yaw_std=0.05, seed=8)
    assert np.array_equal(a['objects']['bottle']['position'], b['objects']['bottle']['position'])
    assert not np.array_equal(a['objects']['bottle']['position'], c['objects']['bottle']['position'])
    errors = np.array([scene.task_context(position_std=0.01, seed=s)['objects']['cube']['position']
                       - scene.object_pose('cube')[0] for s in range(300)])
    assert np.std(errors) == pytest.approx(0.01, rel=0.15)
    assert a['table']['surface_z'] == -0.1 and a['objects']['cube']['role'] == 'graspable'


@pytest.mark.parametrize('spec,match', [
    ('no_such_scene', 'unknown scene'),
    ({'objects': [{'name': 'x', 'model': 'nope.urdf'}]}, 'not found'),
    ({'objects': [{'name': 'x', 'model': 'cube.urdf', 'position': [0.5, 0.1]}]}, 'needs z'),
    ({'objects': [{'name': 'x', 'model': 'cube.urdf', 'position': [0.5, 0.1, float('nan')]}]}, 'finite'),
    ({'objects': [{'name': 'x', 'model': 'cube.urdf', 'position': [0, 0, 0], 'role': 'magic'}]}, 'role'),
    ({'objects': [{'name': 'x', 'model': 'cube.urdf', 'position': [0, 0, 0]},
                  {'name': 'x', 'model': 'cube.urdf', 'position': [0, 0, 0]}]}, 'duplicate'),
    ({'table': {'x_min': 1.0, 'x_max': 0.5}}, 'borders'),
    ({'table': {'height': 1.0}}, 'unknown table fields'),
    ({'noise': {'position_std': -1}}, '>= 0'),
])
def test_invalid_specs_rejected(spec, match):
    with pytest.raises(ValueError, match=match):
        scenes.load_scene_spec(spec)


def test_override_unknown_object_rejected():
    with pytest.raises(ValueError, match='unknown object'):
        scenes.load_scene_spec('microwave', {'objects': {'oven': {'yaw': 0.1}}})


@pytest.mark.parametrize('name, body, radius', [('table_bowl', 'bowl', 0.0862), ('knife_fragile', 'duck', 0.0751)])
def test_obstacle_sphere_fits_the_collision_shapes(client, name, body, radius):
    """The obstacle sphere encloses the body's collision geometry (points sampled on pybullet's own shapes,
    through ray casts from outside toward its centre) and is much smaller than the bounding box's sphere
    (bowl 11.8 cm, duck 10.8 cm); it moves with the body."""
    scene = scenes.Scene(scenes.load_scene_spec(name), client)
    centre, r = scene.obstacle_spheres()[body]
    assert r == pytest.approx(radius, abs=5e-4)
    lo, hi = (np.array(v) for v in pb.getAABB(scene.objects[body].body_id, -1, physicsClientId=client))
    assert r < 0.75 * 0.5 * np.linalg.norm(hi - lo)
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(2000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    starts = centre + 0.5 * dirs
    hits = pb.rayTestBatch(starts.tolist(), (centre - 0.5 * dirs).tolist(), physicsClientId=client)
    points = np.array([h[3] for h in hits if h[0] == scene.objects[body].body_id])
    assert len(points) > 500
    assert np.max(np.linalg.norm(points - centre, axis=1)) <= r + 1e-4
    assert np.max(np.linalg.norm(points - centre, axis=1)) >= r - 0.01       # tight: the shape touches it
    pos, quat = scene.object_pose(body)
    scene.set_object_pose(body, pos + [0.1, -0.05, 0.2], quat)
    moved, r2 = scene.obstacle_spheres(0.01)[body]
    assert np.allclose(moved, centre + [0.1, -0.05, 0.2], atol=1e-6) and r2 == pytest.approx(r + 0.01)
    scene.remove()


@pytest.mark.parametrize('model, n', [('bottle.urdf', 3), ('duck.urdf', 3)])
def test_several_spheres_fit_an_object_resting_on_the_table(client, model, n):
    """scenes.sphere_cover: n spheres that enclose the body's collision geometry (points from ray casts
    against pybullet's own shapes) with less volume than the one enclosing sphere; a bottle becomes a stack."""
    spec = {'name': 'one', 'table': {}, 'objects': [{'name': 'thing', 'model': model, 'role': 'obstacle',
                                                     'position': [0.7, 0.2], 'yaw': 0.4, 'fixed': True}]}
    scene = scenes.Scene(scenes.load_scene_spec(spec), client)
    spheres = scene.obstacle_sphere_sets(n)['thing']
    one_centre, one_r = scene.obstacle_spheres()['thing']
    assert len(spheres) == n and sum(r ** 3 for _, r in spheres) < one_r ** 3
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(3000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    hits = pb.rayTestBatch((one_centre + 0.5 * dirs).tolist(), (one_centre - 0.5 * dirs).tolist(),
                           physicsClientId=client)
    points = np.array([h[3] for h in hits if h[0] == scene.objects['thing'].body_id])
    assert len(points) > 500
    inside = np.min([np.linalg.norm(points - c, axis=1) - r for c, r in spheres], axis=0)
    assert np.max(inside) <= 1e-4                                      # every surface point is covered
    if model == 'bottle.urdf':                                          # a stack along the bottle's axis
        centres = np.array([c for c, _ in spheres])
        assert np.ptp(centres[:, :2], axis=0).max() < 0.005 and np.ptp(centres[:, 2]) > 0.1
    pos, quat = scene.object_pose('thing')
    scene.set_object_pose('thing', pos + [0.05, 0.0, 0.0], quat)
    moved = scene.obstacle_sphere_sets(n, 0.01)['thing']
    assert all(np.allclose(m, c + [0.05, 0.0, 0.0]) and rm == pytest.approx(r + 0.01)
               for (m, rm), (c, r) in zip(moved, spheres))
    scene.remove()
