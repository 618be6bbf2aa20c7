//! The rapier3d world: static colliders for every object and the robot as a
//! kinematic body that is teleported (the thesis moves the robot by setting
//! its pose, not by motor dynamics).

use nalgebra::{Rotation3, UnitQuaternion};
use rapier3d::math::Pose as Iso;
use rapier3d::parry::query::ShapeCastOptions;
use rapier3d::prelude::*;

use crate::error::PoseError;
use crate::pose::{Area, Pose};
use crate::world::{Shape, World};

/// Gap kept between the robot and an obstacle when a move is stopped, metres.
pub const CONTACT_MARGIN: f64 = 1.0e-3;

/// One object of the scene as the renderer sees it: its rapier collider and
/// its colour.
#[derive(Debug, Clone)]
pub struct SceneObject {
    /// Handle of the static collider in [`Scene::physics`].
    pub collider: ColliderHandle,
    /// Flat surface colour.
    pub rgb: [u8; 3],
    /// Name from the world file.
    pub name: String,
}

/// Result of [`Scene::move_towards`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Move {
    /// Where the robot ended.
    pub pose: Pose,
    /// `true` when the move was shortened by the area boundary or an object.
    pub blocked: bool,
}

/// A world built into rapier: static object colliders plus the robot.
pub struct Scene {
    world: World,
    physics: PhysicsWorld,
    objects: Vec<SceneObject>,
    robot_body: RigidBodyHandle,
    robot_shape: Cuboid,
    pose: Pose,
}

impl std::fmt::Debug for Scene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scene")
            .field("world", &self.world.name())
            .field("objects", &self.objects.len())
            .field("pose", &self.pose)
            .finish()
    }
}

/// Rotation `Rz(yaw) * Ry(pitch) * Rx(roll)` as a rapier rotation.
pub fn rpy_rotation(rpy: [f64; 3]) -> Rotation {
    let q =
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]));
    Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize()
}

fn vec3(v: [f64; 3]) -> Vector {
    Vector::new(v[0] as f32, v[1] as f32, v[2] as f32)
}

impl Scene {
    /// Builds the rapier world of `world`; the robot starts at the area centre
    /// with the world's start yaw (it is not checked for collisions until the
    /// first [`Scene::teleport`]).
    pub fn new(world: &World) -> Scene {
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::ZERO;
        let mut objects = Vec::with_capacity(world.objects().len());
        for (i, o) in world.objects().iter().enumerate() {
            let rot = rpy_rotation(o.rpy);
            let builder = match o.shape {
                Shape::Box { size } => ColliderBuilder::cuboid(
                    (size[0] / 2.0) as f32,
                    (size[1] / 2.0) as f32,
                    (size[2] / 2.0) as f32,
                )
                .position(Iso::from_parts(vec3(o.center), rot)),
                // parry cylinders run along local Y; the world format's along
                // local Z: rotate Y onto Z first.
                Shape::Cylinder { radius, length } => {
                    let y_to_z = Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2);
                    ColliderBuilder::cylinder((length / 2.0) as f32, radius as f32)
                        .position(Iso::from_parts(vec3(o.center), rot * y_to_z))
                }
            };
            let name = if o.name.is_empty() {
                format!("objects[{i}]")
            } else {
                o.name.clone()
            };
            let collider = physics.insert_collider(builder.user_data(i as u128).build(), None);
            objects.push(SceneObject {
                collider,
                rgb: o.rgb,
                name,
            });
        }
        let size = world.spec().robot.size;
        let robot_shape = Cuboid::new(Vector::new(
            (size[0] / 2.0) as f32,
            (size[1] / 2.0) as f32,
            (size[2] / 2.0) as f32,
        ));
        let area = world.area();
        let start = Pose::new(
            (area.x[0] + area.x[1]) / 2.0,
            (area.y[0] + area.y[1]) / 2.0,
            world.spec().start_yaw,
        );
        let robot_body = physics.insert_body(
            RigidBodyBuilder::kinematic_position_based().pose(Self::body_pose(&robot_shape, start)),
        );
        physics.insert_collider(
            ColliderBuilder::new(SharedShape::new(robot_shape)).user_data(u128::MAX),
            Some(robot_body),
        );
        // Queries see colliders only after one collision-detection pass.
        physics.detect_collisions(&(), &());
        Scene {
            world: world.clone(),
            physics,
            objects,
            robot_body,
            robot_shape,
            pose: start,
        }
    }

    fn body_pose(shape: &Cuboid, pose: Pose) -> Iso {
        Iso::from_parts(
            Vector::new(pose.x as f32, pose.y as f32, shape.half_extents.z),
            Rotation::from_rotation_z(pose.yaw as f32),
        )
    }

    /// The world this scene was built from.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The robot's allowed area.
    pub fn area(&self) -> &Area {
        self.world.area()
    }

    /// The rapier world (object colliders and the robot body).
    pub fn physics(&self) -> &PhysicsWorld {
        &self.physics
    }

    /// The objects, in world-file order.
    pub fn objects(&self) -> &[SceneObject] {
        &self.objects
    }

    /// Rigid-body handle of the robot (exclude it from camera rays).
    pub fn robot_body(&self) -> RigidBodyHandle {
        self.robot_body
    }

    /// The robot's current pose.
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// Checks that the robot may stand at `pose`: finite, heading within
    /// `[-pi, pi]`, inside the area, not overlapping any object.
    pub fn check_pose(&self, pose: Pose) -> Result<(), PoseError> {
        if !pose.is_finite() {
            return Err(PoseError::NonFinite(pose));
        }
        if pose.yaw.abs() > std::f64::consts::PI {
            return Err(PoseError::HeadingOutOfRange(pose));
        }
        let area = self.area();
        if !area.contains(pose.x, pose.y) {
            return Err(PoseError::OutsideArea {
                pose,
                area: area.as_array(),
            });
        }
        if let Some(object) = self.overlapping_object(pose) {
            return Err(PoseError::Collision {
                pose,
                object: self.objects[object].name.clone(),
            });
        }
        Ok(())
    }

    fn filter(&self) -> QueryFilter<'_> {
        QueryFilter::default().exclude_rigid_body(self.robot_body)
    }

    /// Index of an object the robot footprint at `pose` overlaps, if any.
    fn overlapping_object(&self, pose: Pose) -> Option<usize> {
        let at = Self::body_pose(&self.robot_shape, pose);
        self.physics
            .intersect_shape(at, &self.robot_shape, self.filter())
            .next()
            .map(|(_, c)| c.user_data as usize)
    }

    /// Sets the robot pose instantly. An invalid pose is an error and leaves
    /// the robot where it was.
    pub fn teleport(&mut self, pose: Pose) -> Result<(), PoseError> {
        self.check_pose(pose)?;
        self.set_pose_unchecked(pose.wrapped());
        Ok(())
    }

    fn set_pose_unchecked(&mut self, pose: Pose) {
        self.pose = pose;
        let at = Self::body_pose(&self.robot_shape, pose);
        self.physics.bodies[self.robot_body].set_position(at, true);
    }

    /// Moves the robot in a straight line towards `target`, as far as it can:
    /// the target is first clamped into the area, then the footprint is swept
    /// along the segment with a rapier shape cast and stopped
    /// [`CONTACT_MARGIN`] before the first contact. The heading changes to the
    /// target's only if the turned footprint is free at the end point. The
    /// robot never ends inside geometry or outside the area.
    ///
    /// A non-finite target is an error and leaves the robot where it was.
    pub fn move_towards(&mut self, target: Pose) -> Result<Move, PoseError> {
        if !target.is_finite() {
            return Err(PoseError::NonFinite(target));
        }
        let start = self.pose;
        let (tx, ty) = self.area().clamp(target.x, target.y);
        let mut blocked = (tx, ty) != (target.x, target.y);
        let (dx, dy) = (tx - start.x, ty - start.y);
        let len = dx.hypot(dy);
        let mut end = Pose::new(tx, ty, start.yaw);
        if len > 0.0 {
            let from = Self::body_pose(&self.robot_shape, start);
            let vel = Vector::new(dx as f32, dy as f32, 0.0);
            let options = ShapeCastOptions {
                max_time_of_impact: 1.0,
                target_distance: 0.0,
                // A robot resting at the margin may still slide or back away.
                stop_at_penetration: false,
                compute_impact_geometry_on_penetration: false,
            };
            if let Some((_, hit)) =
                self.physics
                    .cast_shape(&from, vel, &self.robot_shape, options, self.filter())
            {
                let t = (hit.time_of_impact as f64 - CONTACT_MARGIN / len).clamp(0.0, 1.0);
                end = Pose::new(start.x + t * dx, start.y + t * dy, start.yaw);
                blocked = true;
            }
        }
        // f32 sweeps can land a hair inside: fall back to the start.
        if self.overlapping_object(end).is_some() {
            end = start;
            blocked = true;
        }
        let turned = Pose::new(end.x, end.y, target.yaw).wrapped();
        if turned.yaw != end.yaw {
            if self.overlapping_object(turned).is_none() {
                end = turned;
            } else {
                blocked = true;
            }
        }
        self.set_pose_unchecked(end);
        Ok(Move { pose: end, blocked })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn teleport_inside_area_and_refuse_outside() {
        let mut s = Scene::new(&World::builtin("squares").unwrap());
        s.teleport(Pose::new(1.0, -2.0, 1.0)).unwrap();
        assert_eq!(s.pose(), Pose::new(1.0, -2.0, 1.0));
        let e = s.teleport(Pose::new(9.0, 0.0, 0.0)).unwrap_err();
        assert!(matches!(e, PoseError::OutsideArea { .. }));
        assert_eq!(s.pose(), Pose::new(1.0, -2.0, 1.0));
        let e = s.teleport(Pose::new(f64::NAN, 0.0, 0.0)).unwrap_err();
        assert!(matches!(e, PoseError::NonFinite(_)));
    }

    fn pillar_world() -> World {
        let mut spec = World::builtin("squares").unwrap().spec().clone();
        spec.objects.push(crate::world::ObjectSpec {
            name: "pillar".into(),
            shape: Shape::Box {
                size: [1.0, 1.0, 1.0],
            },
            center: [0.0, 2.0, 0.5],
            rpy: [0.0; 3],
            rgb: [9, 9, 9],
        });
        World::from_spec(spec, "test").unwrap()
    }

    #[test]
    fn teleport_into_an_object_is_refused() {
        let mut s = Scene::new(&pillar_world());
        let e = s.teleport(Pose::new(0.0, 2.0, 0.0)).unwrap_err();
        assert!(matches!(e, PoseError::Collision { ref object, .. } if object == "pillar"));
    }

    #[test]
    fn moves_stop_before_contact_and_at_the_boundary() {
        let mut s = Scene::new(&pillar_world());
        s.teleport(Pose::new(0.0, 0.0, std::f64::consts::FRAC_PI_2))
            .unwrap();
        let m = s
            .move_towards(Pose::new(0.0, 4.0, std::f64::consts::FRAC_PI_2))
            .unwrap();
        assert!(m.blocked);
        // Pillar front face at y = 1.5; robot half length 0.1405.
        assert!((m.pose.y - (1.5 - 0.1405)).abs() < 5e-3, "{:?}", m.pose);
        assert!(s.check_pose(m.pose).is_ok());
        let m = s
            .move_towards(Pose::new(20.0, 1.0, std::f64::consts::FRAC_PI_2))
            .unwrap();
        assert!(m.blocked);
        assert_eq!(m.pose.x, 8.0);
    }
}
