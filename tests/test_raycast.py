"""The ray caster against two oracles: vmapped mjx.ray (float32, 1e-4 m) and plain
MuJoCo's mj_ray (float64, 1e-3 m), on a zoo of geom types and on the real scenes."""

import jax
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from irm_nav import envs
from irm_nav.envs import raycast
from irm_nav.envs import sensors
from tests.conftest import forward, to_mujoco

GEOMGROUP = np.array(sensors.LIDAR_GEOMGROUP, dtype=np.uint8)

# Every supported type at a random-looking orientation, static and moving (a mocap body and a
# hinged body), plus geoms the lidar must NOT see: group 3, alpha 0, on the excluded body.
ZOO = """
<mujoco>
  <default><geom contype="0" conaffinity="0"/></default>
  <asset><material name="m" rgba="1 1 1 1"/><material name="clear" rgba="1 1 1 0"/></asset>
  <worldbody>
    <geom type="box" pos="2 0 0.3" size="0.3 0.5 0.4" euler="10 20 30" material="m"/>
    <geom type="box" pos="-2 1 0" size="0.2 0.2 1" material="m"/>
    <geom type="sphere" pos="0 2.5 0.2" size="0.4" material="m"/>
    <geom type="capsule" pos="-1.5 -2 0.3" size="0.25 0.6" euler="60 10 0" material="m"/>
    <geom type="capsule" pos="1 -2 0.3" size="0.2 0.5" material="m"/>
    <geom type="ellipsoid" pos="0 -3 0.5" size="0.5 0.3 0.8" euler="0 30 45" material="m"/>
    <geom type="plane" pos="0 0 -1" size="0 0 1" material="m"/>
    <geom type="plane" pos="0 4 0" size="2 1 1" euler="90 0 0" material="m"/>
    <geom type="box" pos="3 3 0" size="0.5 0.5 0.5" group="3" material="m"/>
    <geom type="box" pos="-3 -3 0" size="0.5 0.5 0.5" material="clear"/>
    <geom type="box" pos="3 -3 0" size="0.5 0.5 0.5" rgba="1 0 0 0"/>
    <body name="mover" mocap="true" pos="-3 2 0.5"><geom type="box" size="0.3 0.3 0.3" material="m"/></body>
    <body name="arm" pos="0 0 0.5">
      <joint name="hinge" type="hinge" axis="0 0 1"/>
      <geom type="capsule" fromto="0.8 0 0 1.4 0 0" size="0.1" material="m"/>
      <geom type="sphere" pos="-1.2 0 0" size="0.2" material="m"/>
      <geom type="ellipsoid" pos="0 1.2 0.1" size="0.3 0.15 0.2" euler="20 0 40" material="m"/>
    </body>
    <body name="self" pos="0 0 0"><geom type="sphere" size="0.5" material="m"/></body>
  </worldbody>
</mujoco>
"""


def mj_ray(model, data, origin, direction, bodyexclude=-1) -> float:
    dist = mujoco.mj_ray(model, data, np.asarray(origin, np.float64), np.asarray(direction, np.float64), GEOMGROUP, 1, bodyexclude, np.zeros(1, np.int32))
    return np.inf if dist < 0 else dist


@pytest.fixture(scope="module")
def zoo():
    model = mujoco.MjModel.from_xml_string(ZOO)
    exclude = [model.body("self").id]
    casters = {impl: jax.jit(sensors.make_caster(impl, model, exclude)) for impl in sensors.LIDAR_IMPLS}
    return model, mjx.put_model(model), exclude[0], casters


def random_rays(rng, n: int, spread: float = 3.0):
    origins = rng.uniform(-spread, spread, (n, 3)) * np.array([1.0, 1.0, 0.3])
    directions = rng.normal(size=(n, 16, 3))
    return origins.astype(np.float32), (directions / np.linalg.norm(directions, axis=-1, keepdims=True)).astype(np.float32)


# batched casts the zoo's geoms one by one; broadcast is the path of scenes with more than
# UNROLL_MAX geoms of a type
@pytest.mark.parametrize("impl", ["unrolled", "broadcast"])
def test_zoo_matches_mjx_ray_and_mj_ray(zoo, impl):
    model, mjx_model, exclude, casters = zoo
    rng = np.random.default_rng(0)
    origins, directions = random_rays(rng, 40)
    hits = 0
    for pose in range(3):  # the mocap box and the hinged arm move between poses
        d = mujoco.MjData(model)
        d.qpos[0] = 1.1 * pose
        d.mocap_pos[0] = [-3.0 + 0.7 * pose, 2.0, 0.5 - 0.2 * pose]
        mujoco.mj_forward(model, d)
        data = forward(mjx_model, mjx.put_data(model, d))
        batched = np.asarray(jax.vmap(casters[impl], in_axes=(None, 0, 0))(data, origins, directions))
        reference = np.asarray(jax.vmap(casters["mjx"], in_axes=(None, 0, 0))(data, origins, directions))
        oracle = np.array([[mj_ray(model, d, o, v, exclude) for v in vs] for o, vs in zip(origins, directions)])
        assert np.array_equal(np.isinf(batched), np.isinf(reference)) and np.array_equal(np.isinf(batched), np.isinf(oracle))
        finite = np.isfinite(oracle)
        np.testing.assert_allclose(batched[finite], reference[finite], atol=1e-4)
        np.testing.assert_allclose(batched[finite], oracle[finite], atol=1e-3)
        hits += finite.sum()
    assert 0.3 * origins.size < hits < 0.95 * 3 * directions.shape[0] * directions.shape[1]  # both hits and misses


@pytest.mark.parametrize("impl", ["unrolled", "broadcast"])
def test_horizontal_rays_give_the_same_ranges_to_the_bit(zoo, impl):
    # horizontal=True takes the rays' z as a known 0 (an upright box's z slab becomes a test of the
    # origin's height); on horizontal rays nothing may change, whatever the geom's type or tilt
    model, mjx_model, exclude, casters = zoo
    level = jax.jit(sensors.make_caster(impl, model, [exclude], horizontal=True))
    rng = np.random.default_rng(1)
    origins, directions = random_rays(rng, 40)
    origins[:, 2] = rng.uniform(-1.5, 1.5, len(origins))  # some above and below the upright boxes
    directions[..., 2] = 0.0
    directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
    d = mujoco.MjData(model)
    d.qpos[0], d.mocap_pos[0] = 0.7, [-2.6, 2.0, 0.4]
    mujoco.mj_forward(model, d)
    data = forward(mjx_model, mjx.put_data(model, d))
    got = np.asarray(jax.vmap(level, in_axes=(None, 0, 0))(data, origins, directions))
    assert np.array_equal(got, np.asarray(jax.vmap(casters[impl], in_axes=(None, 0, 0))(data, origins, directions)))
    oracle = np.array([[mj_ray(model, d, o, v, exclude) for v in vs] for o, vs in zip(origins, directions)])
    assert np.array_equal(np.isinf(got), np.isinf(oracle)) and 0.1 < np.isfinite(got).mean() < 0.9
    np.testing.assert_allclose(got[np.isfinite(got)], oracle[np.isfinite(oracle)], atol=1e-3)


def test_planar_base_keeps_the_lidar_horizontal(get_env):
    # what the planar env's horizontal=True caster relies on: beams with a z component of exactly 0
    c = get_env("static_maze")
    state = c.reset(jax.random.PRNGKey(3))
    for k in jax.random.split(jax.random.PRNGKey(4), 20):
        state = c.step(state, jax.random.uniform(k, (2,), minval=-1.0, maxval=1.0))
    _, directions = c.env.lidar_origin(state.pipeline_state)
    assert c.env.config.dynamics == "planar" and np.all(np.asarray(directions)[:, 2] == 0.0)


def test_zoo_selects_the_visible_geoms(zoo):
    model, _, _, _ = zoo
    scene = raycast.make_scene(model, sensors.LIDAR_GEOMGROUP, [model.body("self").id])
    visible = sorted(int(g) for s in scene.sets for g in s.ids)
    # 8 world geoms + the mocap box + the arm's 3; not group 3, not the two transparent boxes, not "self"
    assert len(visible) == 12
    kinds = {raycast.SUPPORTED[s.kind]: (len(s.ids), len(s.static_pos)) for s in scene.sets}
    assert kinds == {"plane": (2, 2), "sphere": (2, 1), "capsule": (3, 2), "ellipsoid": (2, 1), "box": (3, 2)}


def test_unsupported_geom_type_is_named():
    model = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom name="post" type="cylinder" size="0.1 0.5"/></worldbody></mujoco>')
    with pytest.raises(ValueError, match="'post' is a cylinder; the lidar's caster supports plane, sphere"):
        raycast.make_scene(model, sensors.LIDAR_GEOMGROUP)


@pytest.fixture(scope="module")
def maze(get_env):
    c = get_env("static_maze")
    state = c.reset(jax.random.PRNGKey(0))
    d = to_mujoco(c.env, state.pipeline_state)
    casters = {impl: jax.jit(sensors.make_caster(impl, c.env.mj_model)) for impl in sensors.LIDAR_IMPLS}
    return c.env.mj_model, state.pipeline_state, d, casters


def cast_all(maze, origin, directions):
    model, data, d, casters = maze
    origin, directions = np.asarray(origin, np.float32), np.asarray(directions, np.float32)
    got = {impl: np.asarray(cast(data, origin, directions)) for impl, cast in casters.items()}
    oracle = np.array([mj_ray(model, d, origin, v) for v in directions])
    for impl in ("unrolled", "broadcast"):
        np.testing.assert_allclose(got[impl], got["mjx"], atol=1e-4)
        np.testing.assert_allclose(got[impl], oracle, atol=1e-3)
    return got["unrolled"]


# trap_bottom spans x in [-0.55, 2.05], y in [-0.55, -0.45]; nothing else is east of it at y = -0.55
# until the outer wall's face at x = 4.95


def test_beams_parallel_to_a_wall_face(maze):
    along_x = np.array([[1.0, 0.0, 0.0]])
    just_inside = cast_all(maze, [-2.0, -0.549, 0.3], along_x)  # runs 1 mm inside the south face: hits its end
    just_outside = cast_all(maze, [-2.0, -0.551, 0.3], along_x)  # 1 mm outside: on to the outer wall
    assert just_inside[0] == pytest.approx(1.45, abs=1e-4) and just_outside[0] == pytest.approx(6.95, abs=1e-4)


def test_beams_grazing_a_corner(maze):
    origin = np.array([-2.0, -1.0, 0.3])
    corner = np.array([2.05, -0.55, 0.3])  # trap_bottom's south-east corner: on its silhouette from here
    view = (corner - origin) / np.linalg.norm(corner - origin)
    across = np.array([-view[1], view[0], 0.0])  # points into the wall
    targets = corner + np.array([1e-3, 1e-4, -1e-4, -1e-3])[:, None] * across
    directions = (targets - origin) / np.linalg.norm(targets - origin, axis=-1, keepdims=True)
    ranges = cast_all(maze, origin, directions)
    to_corner = np.linalg.norm(corner - origin)
    np.testing.assert_allclose(ranges[:2], to_corner, atol=2e-2)  # just inside the corner: hits the face by it
    assert (ranges[2:] > to_corner + 2.0).all()  # just outside: passes on to the outer wall


def test_misses_and_rays_from_inside(maze):
    up_and_out = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    assert np.isinf(cast_all(maze, [6.0, 0.0, 0.3], up_and_out)).all()  # the floor is not an obstacle
    inside = cast_all(maze, [0.75, -0.5, 0.3], np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]))  # in trap_bottom's middle
    np.testing.assert_allclose(inside, [0.05, 1.3], atol=1e-4)  # where the ray leaves it


@pytest.mark.parametrize("name", envs.names())
def test_env_lidar_impls_agree_in_every_scene(get_env, name):
    batched, reference = get_env(name), get_env(name, lidar_impl="mjx")
    states = batched.reset_batch(jax.random.split(jax.random.PRNGKey(5), 12))  # test_lidar's batch: the same scan program
    scan = lambda c: np.asarray(jax.vmap(c.lidar, in_axes=(0, None))(states.pipeline_state, jax.random.PRNGKey(0)))
    # rtol: mjx.ray's float32 capsule test drifts by up to 1.3e-4 m at 8 m (dynamic_obstacles'
    # capsules; the batched caster is within 5e-6 m of mj_ray's float64 there)
    np.testing.assert_allclose(scan(batched), scan(reference), atol=1e-4, rtol=3e-5)
