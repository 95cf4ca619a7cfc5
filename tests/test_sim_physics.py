"""Execution physics settings: applied to a cached copy of the scene model, as documented."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from pregrasp.sim.execute import execute
from pregrasp.sim.physics import (DEFAULT_SETTINGS, THICK_OBJECT_SETTINGS, PhysicsSettings, coupling_tendons, geom_groups, physics_model,
                                  settings_for)
from pregrasp.world.objects import load_library_object
from pregrasp.world.scene import SUPPORT_GEOM, TABLE_GEOM, TablePose, scene_for
from tests import sim_fixtures


def test_settings_go_to_a_cached_copy_and_leave_the_scene_alone():
    scene = sim_fixtures.stapler_scene()
    model = physics_model(scene)
    assert model is not scene.model
    assert physics_model(scene) is model  # built once per scene and settings
    assert physics_model(scene, PhysicsSettings(timestep=0.0005)) is not model
    assert model.opt.timestep == DEFAULT_SETTINGS.timestep == 0.001
    assert scene.model.opt.timestep == 0.002  # the planning scene keeps its own
    pad = geom_groups(scene).pads["right"]["ff"]
    assert model.geom_condim[pad] == 6 and scene.model.geom_condim[pad] == 4
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert model.opt.impratio == 10.0
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert not np.any(model.geom_priority)  # a priority geom would impose its friction on the hand


def test_objects_thinner_than_a_centimetre_get_the_fine_step_and_the_others_the_coarse_one():
    """A 0.76 mm card keeps the 1 ms step and 4 ms contacts; a 4 cm stapler gets 2 ms and 8 ms,
    whose contacts still satisfy MuJoCo's two-step minimum; an execution records what it used."""
    card, stapler = sim_fixtures.card_scene(), sim_fixtures.stapler_scene()
    assert settings_for(card) is DEFAULT_SETTINGS and DEFAULT_SETTINGS.timestep == 0.001
    assert settings_for(stapler) is THICK_OBJECT_SETTINGS
    assert THICK_OBJECT_SETTINGS.timestep == 0.002 and THICK_OBJECT_SETTINGS.solref[0] == pytest.approx(4 * THICK_OBJECT_SETTINGS.timestep)
    assert min(stapler.object.extents) >= 0.01 > min(card.object.extents)
    plan = sim_fixtures.grasp_plan()
    record = execute(stapler, plan.phases[:1], plan.initial_q, plan.object_pose, disturbance=None, hold_s=0.0)
    assert record.settings is THICK_OBJECT_SETTINGS


def _collide(m: mujoco.MjModel, a: int, b: int) -> bool:
    return bool(m.geom_contype[a] & m.geom_conaffinity[b] or m.geom_contype[b] & m.geom_conaffinity[a])


def test_an_arm_does_not_collide_with_itself_in_physics_but_with_everything_else():
    """`arm_self_collision` off: the right arm's links and hand never form a contact pair among
    themselves in the physics model, and each still collides with the table, the torso and the
    left arm; the planning scene keeps the arm's self pairs (link1 against link3)."""
    scene = sim_fixtures.stapler_scene()
    m = physics_model(scene)
    name = lambda g: m.body(m.geom_bodyid[g]).name  # noqa: E731
    live = [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]
    right = [g for g in live if name(g).startswith("right/")]
    left = [g for g in live if name(g).startswith("left/")]
    table, torso = m.geom(TABLE_GEOM).id, next(g for g in live if name(g) == "torso")
    assert len(right) > 20 and not any(_collide(m, a, b) for a in right for b in right)
    assert all(_collide(m, g, table) and _collide(m, g, torso) and _collide(m, g, left[0]) for g in right)
    link1, link3 = (next(g for g in right if name(g).endswith(f"link{k}")) for k in (1, 3))
    assert _collide(scene.model, link1, link3) and not _collide(m, link1, link3)


def test_dropping_the_arms_self_pairs_leaves_an_execution_unchanged():
    """Those pairs never touch in a plan checked free of them: the stapler's grasp executes to
    the same record with and without them."""
    scene = sim_fixtures.stapler_scene()
    plan = sim_fixtures.grasp_plan()
    with_pairs = execute(scene, plan.phases, plan.initial_q, plan.object_pose, disturbance=None,
                         settings=dataclasses.replace(settings_for(scene), arm_self_collision=True))
    without = execute(scene, plan.phases, plan.initial_q, plan.object_pose, disturbance=None)
    assert np.array_equal(with_pairs.hold.object_pose, without.hold.object_pose)
    assert np.array_equal(with_pairs.phases[-1].palm_pose, without.phases[-1].palm_pose)


def test_contacts_mix_to_the_documented_values():
    """At the reference grasp's squeeze (kinematically, pads slightly inside the stapler) the
    pad–object contacts are soft-finger contacts with the hand's friction, the table–object
    ones have the object's own (lower) sliding friction."""
    scene = sim_fixtures.stapler_scene()
    plan = sim_fixtures.grasp_plan()
    model = physics_model(scene)
    data = mujoco.MjData(model)
    q = plan.initial_q.copy()
    index = {n: i for i, n in enumerate(scene.joint_names)}
    for phase in plan.phases[:3]:  # approach, close, squeeze
        for name, value in zip(phase.trajectory.joint_names, phase.trajectory.positions[-1]):
            q[index[name]] = value
    data.qpos[scene.qpos_index] = q
    data.qpos[scene.object_qpos] = scene.object_pose_qpos(plan.object_pose) - np.array([0, 0, 1e-4, 0, 0, 0, 0])
    mujoco.mj_forward(model, data)
    groups = geom_groups(scene)
    pads, objects, table = set(groups.pads["right"].values()), set(groups.object), set(groups.table)
    pad_contacts = table_contacts = 0
    for i in range(data.ncon):
        g1, g2 = (int(g) for g in data.contact.geom[i])
        if {g1, g2} & pads and {g1, g2} & objects:
            pad_contacts += 1
            assert data.contact.dim[i] == 6
            assert data.contact.friction[i][0] == pytest.approx(1.0)
            assert data.contact.friction[i][2] == pytest.approx(DEFAULT_SETTINGS.pad_friction[1])  # torsion: the pad's
        if {g1, g2} & table and {g1, g2} & objects:
            table_contacts += 1
            assert data.contact.friction[i][0] == pytest.approx(scene.object.friction) == 0.4
    assert pad_contacts >= 3 and table_contacts >= 1


def test_an_object_of_several_parts_rests_on_the_table_through_its_convex_hull():
    """The CD's collision model is 16 convex wedges; its table contact is one support geom, its
    convex hull, that collides with the table alone: a few contacts at rest instead of 4 per
    wedge, and the hand still touches the wedges."""
    scene = scene_for(load_library_object("cd"))
    assert len(scene.object.convex_parts) > 1
    m = scene.model
    support = m.geom(SUPPORT_GEOM).id
    assert m.geom_contype[support] == 0 and m.geom_conaffinity[support] == 0
    assert support not in scene.object_geoms and len(scene.object_geoms) == len(scene.object.convex_parts)
    pairs = {(int(m.pair_geom1[p]), int(m.pair_geom2[p])) for p in range(m.npair)}
    assert (m.geom(TABLE_GEOM).id, support) in pairs
    model = physics_model(scene)
    data = mujoco.MjData(model)
    data.qpos[scene.object_qpos] = scene.object_pose_qpos(TablePose(0.6, -0.3, 0.4))
    mujoco.mj_forward(model, data)
    for _ in range(300):
        mujoco.mj_step(model, data)
    table = model.geom(TABLE_GEOM).id
    on_table = [tuple(int(g) for g in data.contact.geom[i]) for i in range(data.ncon) if table in data.contact.geom[i]]
    object_contacts = [c for c in on_table if set(c) & set(geom_groups(scene).object)]
    assert 3 <= len(object_contacts) <= 8 and all(support in c for c in object_contacts)
    dof = model.jnt_dofadr[model.joint("object_free").id]
    assert float(np.linalg.norm(data.qvel[dof:dof + 3])) < 1e-3  # at rest


def test_coupling_tendons_are_the_fingers_j0_j1_pairs():
    scene = sim_fixtures.stapler_scene()
    names = [scene.model.tendon(t).name for t in coupling_tendons(scene.model)]
    assert len(names) == 8  # four fingers with a J0–J1 tendon on each of two hands
    assert all(n.endswith("J1c") for n in names)
    tight = physics_model(scene, PhysicsSettings(coupling_slack_m=1e-4))
    t = coupling_tendons(tight)[0]
    assert tuple(tight.tendon_range[t]) == (-1e-4, 1e-4)
    assert tuple(scene.model.tendon_range[t]) == (-0.001, 0.001)


@pytest.mark.parametrize(
    "kwargs",
    [dict(timestep=0.003), dict(timestep=0.0), dict(integrator="verlet"), dict(pad_condim=5), dict(cone="round")],
)
def test_bad_settings_are_refused(kwargs):
    with pytest.raises(ValueError):
        PhysicsSettings(**kwargs)
