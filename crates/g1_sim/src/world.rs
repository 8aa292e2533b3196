//! Static scene: floor, table and net as rapier colliders (the robot's feet and
//! links touch them; the ball's contacts use the same geometry in f64, see `ball`).

use crate::robot::{RACKET_GROUP, ROBOT_GROUP, WORLD_GROUP};
use ball_model::Table;
use rapier3d::prelude::*;

/// Thickness of the table top slab, m.
const TABLE_THICKNESS: f32 = 0.03;

/// Adds floor, table top and net to `world` (table frame: origin at the centre of the top).
pub fn add_scene(world: &mut PhysicsWorld, table: &Table) {
    let groups = InteractionGroups::new(
        WORLD_GROUP,
        ROBOT_GROUP | RACKET_GROUP,
        InteractionTestMode::And,
    );
    let floor_z = -table.height as f32;
    world.insert_collider(
        ColliderBuilder::cuboid(20.0, 20.0, 0.5)
            .translation(Vector::new(0.0, 0.0, floor_z - 0.5))
            .friction(1.0)
            .collision_groups(groups)
            .build(),
        None,
    );
    world.insert_collider(
        ColliderBuilder::cuboid(
            0.5 * table.length as f32,
            0.5 * table.width as f32,
            0.5 * TABLE_THICKNESS,
        )
        .translation(Vector::new(0.0, 0.0, -0.5 * TABLE_THICKNESS))
        .collision_groups(groups)
        .build(),
        None,
    );
    let half_width = 0.5 * table.width as f32 + table.net_overhang as f32;
    world.insert_collider(
        ColliderBuilder::cuboid(0.001, half_width, 0.5 * table.net_height as f32)
            .translation(Vector::new(0.0, 0.0, 0.5 * table.net_height as f32))
            .collision_groups(groups)
            .build(),
        None,
    );
}
