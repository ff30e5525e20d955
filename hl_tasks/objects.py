"""Task objects built from primitives (no downloaded assets).

Each builder returns a ManiSkill ``Actor``; ``OBJECT_SPECS`` holds the geometry that placement,
success checks and the oracles need. Local frames: the origin is at the bottom centre of the object
in its rest pose (so a resting object has pose z = 0 on the table), x along its long side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sapien

OBJECT_KINDS = ("sponge", "football", "plush", "hammer", "round_bowl", "rect_bowl")
TARGET_KINDS = ("sponge", "football")
OBSTACLE_KINDS = ("plush", "hammer")
BOWL_KINDS = ("round_bowl", "rect_bowl")


@dataclass(frozen=True)
class ObjectSpec:
    kind: str
    footprint_half: tuple[float, float]
    """Half extents (x, y) of a rectangle in the local frame covering the footprint (m)."""
    height: float
    """Height of the object's top above the table when at rest (m)."""
    grasp_width: float
    """Width across the narrow side, which the gripper closes on (m)."""
    inner_half_extent: tuple[float, float] = (0.0, 0.0)
    """Bowls: inner footprint half sizes (x, y); a round bowl has both equal to its inner radius."""
    floor_top: float = 0.0
    """Bowls: height of the top of the floor above the table (m)."""


SPONGE_HALF = (0.05, 0.0325, 0.0175)
FOOTBALL_RADIUS = 0.03
ROUND_BOWL_RADIUS = 0.08  # outer
RECT_BOWL_HALF = (0.11, 0.075)  # outer
BOWL_WALL_T = 0.008
BOWL_FLOOR_T = 0.008
BOWL_HEIGHT = 0.05

OBJECT_SPECS: dict[str, ObjectSpec] = {
    "sponge": ObjectSpec("sponge", SPONGE_HALF[:2], 2 * SPONGE_HALF[2], 2 * SPONGE_HALF[1]),
    "football": ObjectSpec("football", (FOOTBALL_RADIUS,) * 2, 2 * FOOTBALL_RADIUS, 2 * FOOTBALL_RADIUS),
    "plush": ObjectSpec("plush", (0.036, 0.044), 0.128, 0.07),
    "hammer": ObjectSpec("hammer", (0.083, 0.04), 0.04, 0.024),
    "round_bowl": ObjectSpec(
        "round_bowl",
        (ROUND_BOWL_RADIUS,) * 2,
        BOWL_HEIGHT,
        BOWL_WALL_T,
        inner_half_extent=(ROUND_BOWL_RADIUS - BOWL_WALL_T,) * 2,
        floor_top=BOWL_FLOOR_T,
    ),
    "rect_bowl": ObjectSpec(
        "rect_bowl",
        RECT_BOWL_HALF,
        BOWL_HEIGHT,
        BOWL_WALL_T,
        inner_half_extent=(RECT_BOWL_HALF[0] - BOWL_WALL_T, RECT_BOWL_HALF[1] - BOWL_WALL_T),
        floor_top=BOWL_FLOOR_T,
    ),
}


def _mat(rgb, roughness=0.9):
    return sapien.render.RenderMaterial(base_color=[*rgb, 1.0], roughness=roughness, metallic=0.0, specular=0.1)


def _physx(friction=1.0):
    return sapien.physx.PhysxMaterial(static_friction=friction, dynamic_friction=friction, restitution=0.0)


_Z_UP_CYLINDER = sapien.Pose(q=[0.7071068, 0.0, 0.7071068, 0.0])  # SAPIEN cylinders lie along x


def build_sponge(scene, name: str = "sponge"):
    """A kitchen sponge: a yellow foam block with a green scouring pad on one face.

    Spawned pad up (face up) or flipped (back side up); the two faces look different from above.
    """
    hx, hy, hz = SPONGE_HALF
    pad = 0.008
    b = scene.create_actor_builder()
    b.add_box_collision(sapien.Pose([0, 0, hz]), [hx, hy, hz], material=_physx(1.2), density=200)
    b.add_box_visual(sapien.Pose([0, 0, (2 * hz - pad) / 2]), [hx, hy, (2 * hz - pad) / 2], material=_mat([0.95, 0.8, 0.15]))
    b.add_box_visual(sapien.Pose([0, 0, 2 * hz - pad / 2]), [hx * 0.999, hy * 0.999, pad / 2], material=_mat([0.1, 0.55, 0.2]))
    b.initial_pose = sapien.Pose([0, 0, 0])
    return b.build(name=name)


def _icosahedron_vertices() -> np.ndarray:
    phi = (1 + 5**0.5) / 2
    v = []
    for a in (-1, 1):
        for c in (-phi, phi):
            v += [(0, a, c), (a, c, 0), (c, 0, a)]
    v = np.array(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def build_football(scene, name: str = "football"):
    """A toy football: a white sphere with twelve dark patches (the pentagons of a classic ball)."""
    r = FOOTBALL_RADIUS
    b = scene.create_actor_builder()
    b.add_sphere_collision(sapien.Pose([0, 0, r]), r, material=_physx(1.0), density=150)
    b.add_sphere_visual(sapien.Pose([0, 0, r]), r, material=_mat([0.95, 0.95, 0.95], 0.6))
    patch_r = 0.36 * r
    for d in _icosahedron_vertices():
        centre = np.array([0, 0, r]) + d * (r - patch_r + 0.0015)
        b.add_sphere_visual(sapien.Pose(centre), patch_r, material=_mat([0.08, 0.08, 0.1], 0.6))
    b.initial_pose = sapien.Pose([0, 0, 0])
    return b.build(name=name)


def build_plush(scene, name: str = "plush"):
    """A plush teddy: rounded body, head and ears in soft brown (spheres only)."""
    brown, light = _mat([0.62, 0.42, 0.3], 1.0), _mat([0.85, 0.68, 0.55], 1.0)
    parts = [  # (centre, radius, material)
        ((0.0, 0.0, 0.042), 0.034, brown),  # body
        ((0.0, 0.0, 0.094), 0.026, brown),  # head
        ((0.0, 0.018, 0.117), 0.011, light),  # ears
        ((0.0, -0.018, 0.117), 0.011, light),
        ((0.022, 0.0, 0.089), 0.01, light),  # snout
        ((0.015, 0.03, 0.04), 0.013, brown),  # paws
        ((0.015, -0.03, 0.04), 0.013, brown),
    ]
    b = scene.create_actor_builder()
    seat = sapien.Pose([0, 0, 0.009]) * _Z_UP_CYLINDER  # a flat bottom: the teddy sits, it does not roll
    b.add_cylinder_collision(seat, 0.03, 0.009, material=_physx(1.0), density=250)
    b.add_cylinder_visual(seat, 0.03, 0.009, material=brown)
    for c, rad, m in parts:
        b.add_sphere_collision(sapien.Pose(c), rad, material=_physx(1.0), density=250)
        b.add_sphere_visual(sapien.Pose(c), rad, material=m)
    b.initial_pose = sapien.Pose([0, 0, 0])
    return b.build(name=name)


def build_hammer(scene, name: str = "hammer"):
    """A toy hammer lying on its side: a wooden handle along x and a red head at +x."""
    b = scene.create_actor_builder()
    handle = ([-0.015, 0.0, 0.012], [0.065, 0.012, 0.012])
    head = ([0.065, 0.0, 0.02], [0.018, 0.04, 0.02])
    for (c, h), m in ((handle, _mat([0.8, 0.6, 0.3])), (head, _mat([0.85, 0.15, 0.12]))):
        b.add_box_collision(sapien.Pose(c), h, material=_physx(1.0), density=400)
        b.add_box_visual(sapien.Pose(c), h, material=m)
    b.initial_pose = sapien.Pose([0, 0, 0])
    return b.build(name=name)


BOWL_COLORS = {"blue": (0.2, 0.35, 0.8), "orange": (0.9, 0.5, 0.1)}
"""the round bowl is blue, the rectangle tray orange (HLPlaceRectBowl-v1's ``tray_color`` can make it blue)"""


def build_round_bowl(scene, name: str = "round_bowl", segments: int = 20):
    """A hollow round bowl: a floor disc and a wall of box segments (a real container)."""
    r, t, h = ROUND_BOWL_RADIUS, BOWL_WALL_T, BOWL_HEIGHT
    m, pm = _mat(BOWL_COLORS["blue"], 0.8), _physx(0.8)
    b = scene.create_actor_builder()
    floor = sapien.Pose([0, 0, BOWL_FLOOR_T / 2]) * _Z_UP_CYLINDER
    b.add_cylinder_collision(floor, r, BOWL_FLOOR_T / 2, material=pm, density=600)
    b.add_cylinder_visual(floor, r, BOWL_FLOOR_T / 2, material=m)
    seg_half = np.pi * r / segments * 1.08
    for k in range(segments):
        a = 2 * np.pi * k / segments
        q = [np.cos(a / 2), 0, 0, np.sin(a / 2)]
        p = sapien.Pose([(r - t / 2) * np.cos(a), (r - t / 2) * np.sin(a), h / 2], q)
        b.add_box_collision(p, [t / 2, seg_half, h / 2], material=pm, density=600)
        b.add_box_visual(p, [t / 2, seg_half, h / 2], material=m)
    b.initial_pose = sapien.Pose([0, 0, 0])
    return b.build(name=name)


def build_rect_bowl(scene, name: str = "rect_bowl", color: str = "orange"):
    """A hollow rectangle bowl (tray): a floor plate and four walls. Held out of all training data."""
    hx, hy = RECT_BOWL_HALF
    t, h = BOWL_WALL_T, BOWL_HEIGHT
    m, pm = _mat(BOWL_COLORS[color], 0.8), _physx(0.8)
    b = scene.create_actor_builder()
    boxes = [
        ([0, 0, BOWL_FLOOR_T / 2], [hx, hy, BOWL_FLOOR_T / 2]),
        ([hx - t / 2, 0, h / 2], [t / 2, hy, h / 2]),
        ([-hx + t / 2, 0, h / 2], [t / 2, hy, h / 2]),
        ([0, hy - t / 2, h / 2], [hx, t / 2, h / 2]),
        ([0, -hy + t / 2, h / 2], [hx, t / 2, h / 2]),
    ]
    for c, half in boxes:
        b.add_box_collision(sapien.Pose(c), half, material=pm, density=600)
        b.add_box_visual(sapien.Pose(c), half, material=m)
    b.initial_pose = sapien.Pose([0, 0, 0])
    return b.build(name=name)


BUILDERS = {
    "sponge": build_sponge,
    "football": build_football,
    "plush": build_plush,
    "hammer": build_hammer,
    "round_bowl": build_round_bowl,
    "rect_bowl": build_rect_bowl,
}


def build_workspace_surface(scene, name: str = "table"):
    """A static, plain matte grey table top covering the ground (top face at z = 0)."""
    b = scene.create_actor_builder()
    b.add_plane_collision(sapien.Pose(p=[0, 0, 0], q=[0.7071068, 0, -0.7071068, 0]), material=_physx(0.8))
    b.add_box_visual(sapien.Pose([0, 0, -0.01]), [8.0, 8.0, 0.01], material=_mat([0.55, 0.55, 0.52], 1.0))
    b.initial_pose = sapien.Pose()
    return b.build_static(name=name)


def in_bowl_footprint(kind: str, obj_xy_local: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Whether points given in the bowl's local xy frame lie inside its inner footprint."""
    hx, hy = OBJECT_SPECS[kind].inner_half_extent
    if kind == "round_bowl":
        return np.linalg.norm(obj_xy_local, axis=-1) <= hx - margin
    return (np.abs(obj_xy_local[..., 0]) <= hx - margin) & (np.abs(obj_xy_local[..., 1]) <= hy - margin)
