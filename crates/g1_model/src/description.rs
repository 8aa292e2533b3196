//! A robot's kinematic tree and mass properties, read from URDF through urdf-rs.
//!
//! [`Description::g1`] is the project's own G1 29-DoF description
//! (`crates/g1_model/models/g1_29dof_hitter.urdf`, built into the binary): Unitree's kinematics,
//! limits, masses and inertias with primitive collision shapes.
//! [`Description::from_urdf_file`] loads any URDF of a tree of revolute and fixed
//! joints, the official one included; its mesh collisions become boxes (see
//! [`Shape::Mesh`]).

use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};
use std::path::{Path, PathBuf};

/// The project's G1 description, embedded.
pub const G1_URDF: &str = include_str!("../models/g1_29dof_hitter.urdf");

/// Errors while reading or checking a robot description.
#[derive(Debug, thiserror::Error)]
pub enum DescriptionError {
    /// urdf-rs could not read the file.
    #[error("{origin}: {source}")]
    Urdf {
        /// File path or "embedded G1".
        origin: String,
        /// The parser's error.
        source: urdf_rs::UrdfError,
    },
    /// A joint names a link that does not exist.
    #[error("joint `{joint}` refers to unknown link `{link}`")]
    UnknownLink {
        /// The joint.
        joint: String,
        /// The missing link.
        link: String,
    },
    /// The links do not form one tree.
    #[error("the links do not form one tree: {0}")]
    NotATree(String),
    /// A joint type the simulator does not model.
    #[error(
        "joint `{joint}` has type {kind}; only revolute, continuous and fixed joints are supported"
    )]
    UnsupportedJoint {
        /// The joint.
        joint: String,
        /// Its URDF type.
        kind: String,
    },
    /// A non-physical number.
    #[error("{what}: {detail}")]
    Invalid {
        /// Link or joint name and field.
        what: String,
        /// What is wrong.
        detail: String,
    },
}

/// A collision primitive in its link's frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// Box with half extents.
    Box {
        /// Half extents along x, y, z, m.
        half_extents: Vector3<f64>,
    },
    /// Capsule along the local z axis.
    Capsule {
        /// Radius, m.
        radius: f64,
        /// Half length of the cylindrical part, m.
        half_length: f64,
    },
    /// Cylinder along the local z axis (URDF convention).
    Cylinder {
        /// Radius, m.
        radius: f64,
        /// Half height, m.
        half_length: f64,
    },
    /// Sphere.
    Sphere {
        /// Radius, m.
        radius: f64,
    },
    /// A mesh file (the simulator collides with the convex hull of a binary
    /// STL's vertices, scaled; see [`Description::mesh_collisions`]).
    Mesh {
        /// The file named in the URDF.
        filename: PathBuf,
        /// The URDF's `scale` per axis (1 when absent; a millimetre STL
        /// carries 0.001).
        scale: Vector3<f64>,
    },
}

/// One collision shape.
#[derive(Debug, Clone, PartialEq)]
pub struct Collision {
    /// Pose of the shape in the link frame.
    pub origin: Isometry3<f64>,
    /// The shape.
    pub shape: Shape,
}

/// Mass properties of a link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertial {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass in the link frame, m.
    pub com: Vector3<f64>,
    /// Inertia about the centre of mass, in the link frame, kg m².
    pub inertia: Matrix3<f64>,
}

/// A link.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// URDF name.
    pub name: String,
    /// Mass properties (a massless link when the URDF has none).
    pub inertial: Inertial,
    /// Collision shapes.
    pub collisions: Vec<Collision>,
}

/// Joint type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// One rotational degree of freedom with limits.
    Revolute,
    /// Rigid connection.
    Fixed,
}

/// Joint limits (URDF `<limit>`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Lower position limit, rad.
    pub lower: f64,
    /// Upper position limit, rad.
    pub upper: f64,
    /// Effort limit, N m.
    pub effort: f64,
    /// Velocity limit, rad/s.
    pub velocity: f64,
}

/// A joint between two links.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// URDF name.
    pub name: String,
    /// Type.
    pub kind: JointKind,
    /// Index of the parent link.
    pub parent: usize,
    /// Index of the child link.
    pub child: usize,
    /// Pose of the joint (and of the child link at q = 0) in the parent link frame.
    pub origin: Isometry3<f64>,
    /// Rotation axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Limits (revolute joints).
    pub limits: Limits,
}

/// A robot: links, joints (URDF file order) and the root link.
#[derive(Debug, Clone, PartialEq)]
pub struct Description {
    /// Robot name.
    pub name: String,
    /// Links in file order.
    pub links: Vec<Link>,
    /// Joints in file order.
    pub joints: Vec<Joint>,
    /// Index of the root link.
    pub root: usize,
    /// Indices into `joints` of the revolute joints, in file order (for the G1
    /// this is the Unitree SDK motor order).
    pub actuated: Vec<usize>,
    /// Joint indices ordered so every parent comes before its child.
    pub topological: Vec<usize>,
}

fn isometry(pose: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = *pose.xyz;
    let [r, p, yaw] = *pose.rpy;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, p, yaw),
    )
}

/// A pose with every number finite (a NaN origin was accepted and spread NaN
/// through the kinematics).
fn finite_isometry(
    pose: &urdf_rs::Pose,
    what: impl Fn() -> String,
) -> Result<Isometry3<f64>, DescriptionError> {
    if pose
        .xyz
        .iter()
        .chain(pose.rpy.iter())
        .all(|v| v.is_finite())
    {
        Ok(isometry(pose))
    } else {
        Err(DescriptionError::Invalid {
            what: what(),
            detail: format!(
                "origin xyz {:?} rpy {:?} is not finite",
                *pose.xyz, *pose.rpy
            ),
        })
    }
}

/// A collision shape whose sizes are finite and positive (and a mesh scale
/// that is finite, positive and applied).
fn checked_shape(
    geometry: &urdf_rs::Geometry,
    what: impl Fn() -> String,
) -> Result<Shape, DescriptionError> {
    let sizes: Vec<f64> = match geometry {
        urdf_rs::Geometry::Box { size } => size.to_vec(),
        urdf_rs::Geometry::Capsule { radius, length }
        | urdf_rs::Geometry::Cylinder { radius, length } => {
            vec![*radius, length + f64::MIN_POSITIVE]
        }
        urdf_rs::Geometry::Sphere { radius } => vec![*radius],
        urdf_rs::Geometry::Mesh { scale, .. } => scale.map_or(vec![1.0], |s| s.to_vec()),
    };
    if sizes.iter().all(|v| v.is_finite() && *v > 0.0) {
        Ok(shape(geometry))
    } else {
        Err(DescriptionError::Invalid {
            what: what(),
            detail: format!("sizes {sizes:?} must be finite and positive"),
        })
    }
}

fn shape(geometry: &urdf_rs::Geometry) -> Shape {
    match geometry {
        urdf_rs::Geometry::Box { size } => Shape::Box {
            half_extents: Vector3::new(size[0], size[1], size[2]) * 0.5,
        },
        urdf_rs::Geometry::Capsule { radius, length } => Shape::Capsule {
            radius: *radius,
            half_length: 0.5 * length,
        },
        urdf_rs::Geometry::Cylinder { radius, length } => Shape::Cylinder {
            radius: *radius,
            half_length: 0.5 * length,
        },
        urdf_rs::Geometry::Sphere { radius } => Shape::Sphere { radius: *radius },
        urdf_rs::Geometry::Mesh { filename, scale } => Shape::Mesh {
            filename: PathBuf::from(filename),
            scale: scale.map_or(Vector3::repeat(1.0), |s| Vector3::new(s[0], s[1], s[2])),
        },
    }
}

fn inertial(link: &urdf_rs::Link) -> Result<Inertial, DescriptionError> {
    let i = &link.inertial;
    let frame = finite_isometry(&i.origin, || format!("link `{}` inertial", link.name))?;
    let local = Matrix3::new(
        i.inertia.ixx,
        i.inertia.ixy,
        i.inertia.ixz,
        i.inertia.ixy,
        i.inertia.iyy,
        i.inertia.iyz,
        i.inertia.ixz,
        i.inertia.iyz,
        i.inertia.izz,
    );
    let r = frame.rotation.to_rotation_matrix();
    let inertia = r.matrix() * local * r.matrix().transpose();
    let mass = i.mass.value;
    // A physical inertia tensor is positive semi-definite: negative principal
    // moments were accepted before.
    let physical = inertia.iter().all(|x| x.is_finite())
        && local.symmetric_eigenvalues().iter().all(|&m| m >= -1e-12);
    if !(mass.is_finite() && mass >= 0.0 && physical) {
        return Err(DescriptionError::Invalid {
            what: format!("link `{}` inertial", link.name),
            detail: format!("mass {mass} or inertia not finite and non-negative"),
        });
    }
    Ok(Inertial {
        mass,
        com: frame.translation.vector,
        inertia,
    })
}

/// The largest URDF file read (the G1's is 40 kB).
pub const MAX_URDF_BYTES: u64 = 16 << 20;

/// How deep a URDF's elements may nest before it is refused unparsed.
pub const MAX_XML_DEPTH: usize = 64;

/// The deepest element nesting of an XML text, counted from its tags
/// (comments, declarations and self-closing tags do not nest). A cheap
/// guard, not a validator: the parser still judges the document.
fn xml_depth(text: &str) -> usize {
    let (mut depth, mut deepest) = (0usize, 0usize);
    let mut rest = text;
    while let Some(open) = rest.find('<') {
        rest = &rest[open..];
        if rest.starts_with("<!--") {
            rest = rest.find("-->").map_or("", |end| &rest[end + 3..]);
            continue;
        }
        let Some(close) = rest.find('>') else { break };
        let tag = &rest[..=close];
        if tag.starts_with("</") {
            depth = depth.saturating_sub(1);
        } else if !(tag.starts_with("<?") || tag.starts_with("<!") || tag.ends_with("/>")) {
            depth += 1;
            deepest = deepest.max(depth);
        }
        rest = &rest[close + 1..];
    }
    deepest
}

impl Description {
    /// The project's own G1 29-DoF description (primitive collisions).
    pub fn g1() -> Self {
        Self::from_urdf_str(G1_URDF, "embedded G1")
            .expect("the embedded G1 description is checked by the tests")
    }

    /// Reads a URDF file.
    pub fn from_urdf_file(path: &Path) -> Result<Self, DescriptionError> {
        let origin = path.display().to_string();
        let io = |e: std::io::Error| DescriptionError::Urdf {
            origin: origin.clone(),
            source: urdf_rs::UrdfError::from(e),
        };
        // Only a regular file of a sane size: a path naming a device reads for ever.
        let meta = std::fs::metadata(path).map_err(io)?;
        if !meta.is_file() || meta.len() > MAX_URDF_BYTES {
            return Err(DescriptionError::Invalid {
                what: origin.clone(),
                detail: format!("not a regular file of at most {MAX_URDF_BYTES} bytes"),
            });
        }
        let text = std::fs::read_to_string(path).map_err(io)?;
        Self::from_urdf_str(&text, &path.display().to_string())
    }

    /// Parses URDF text; `origin` names it in errors.
    pub fn from_urdf_str(text: &str, origin: &str) -> Result<Self, DescriptionError> {
        // The XML parser recurses per element: 100,000 nested elements
        // overflowed the stack. A URDF is a few levels deep.
        let depth = xml_depth(text);
        if depth > MAX_XML_DEPTH {
            return Err(DescriptionError::Invalid {
                what: origin.to_string(),
                detail: format!(
                    "elements nested {depth} deep (a URDF needs at most {MAX_XML_DEPTH})"
                ),
            });
        }
        let robot = urdf_rs::read_from_string(text).map_err(|source| DescriptionError::Urdf {
            origin: origin.to_string(),
            source,
        })?;
        Self::from_urdf(&robot)
    }

    /// Builds a description from urdf-rs data and checks it is one tree.
    pub fn from_urdf(robot: &urdf_rs::Robot) -> Result<Self, DescriptionError> {
        let links = robot
            .links
            .iter()
            .map(|l| {
                Ok(Link {
                    name: l.name.clone(),
                    inertial: inertial(l)?,
                    collisions: l
                        .collision
                        .iter()
                        .map(|c| {
                            let what = || format!("link `{}` collision", l.name);
                            Ok(Collision {
                                origin: finite_isometry(&c.origin, what)?,
                                shape: checked_shape(&c.geometry, what)?,
                            })
                        })
                        .collect::<Result<_, DescriptionError>>()?,
                })
            })
            .collect::<Result<Vec<_>, DescriptionError>>()?;
        let index = |joint: &str, name: &str| {
            links
                .iter()
                .position(|l| l.name == name)
                .ok_or_else(|| DescriptionError::UnknownLink {
                    joint: joint.to_string(),
                    link: name.to_string(),
                })
        };
        let mut joints = Vec::with_capacity(robot.joints.len());
        for j in &robot.joints {
            let kind = match j.joint_type {
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    JointKind::Revolute
                }
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                ref other => {
                    return Err(DescriptionError::UnsupportedJoint {
                        joint: j.name.clone(),
                        kind: format!("{other:?}"),
                    })
                }
            };
            let axis = Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]);
            let axis = Unit::try_new(axis, 1e-9).ok_or_else(|| DescriptionError::Invalid {
                what: format!("joint `{}` axis", j.name),
                detail: "zero length".into(),
            })?;
            let continuous = matches!(j.joint_type, urdf_rs::JointType::Continuous);
            let limits = Limits {
                lower: if continuous {
                    f64::NEG_INFINITY
                } else {
                    j.limit.lower
                },
                upper: if continuous {
                    f64::INFINITY
                } else {
                    j.limit.upper
                },
                effort: j.limit.effort,
                velocity: j.limit.velocity,
            };
            let ordered = matches!(
                limits.lower.partial_cmp(&limits.upper),
                Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)
            );
            if kind == JointKind::Revolute && !ordered {
                return Err(DescriptionError::Invalid {
                    what: format!("joint `{}` limits", j.name),
                    detail: format!("lower {} > upper {}", limits.lower, limits.upper),
                });
            }
            // Effort and velocity limits bound torques (`clamp(-e, e)` panics on
            // NaN or a negative e): finite and non-negative, or refused here.
            for (what, v) in [("effort", limits.effort), ("velocity", limits.velocity)] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(DescriptionError::Invalid {
                        what: format!("joint `{}` {what} limit", j.name),
                        detail: format!("{v} (must be finite and >= 0)"),
                    });
                }
            }
            joints.push(Joint {
                name: j.name.clone(),
                kind,
                parent: index(&j.name, &j.parent.link)?,
                child: index(&j.name, &j.child.link)?,
                origin: finite_isometry(&j.origin, || format!("joint `{}`", j.name))?,
                axis,
                limits,
            });
        }
        let (root, topological) = tree_order(&links, &joints)?;
        let actuated = (0..joints.len())
            .filter(|&i| joints[i].kind == JointKind::Revolute)
            .collect();
        Ok(Self {
            name: robot.name.clone(),
            links,
            joints,
            root,
            actuated,
            topological,
        })
    }

    /// Number of actuated (revolute) joints.
    pub fn dof(&self) -> usize {
        self.actuated.len()
    }

    /// Index of a link by name.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// Total mass, kg.
    pub fn total_mass(&self) -> f64 {
        self.links.iter().map(|l| l.inertial.mass).sum()
    }

    /// The actuated joints' names in order.
    pub fn actuated_names(&self) -> impl Iterator<Item = &str> {
        self.actuated.iter().map(|&j| self.joints[j].name.as_str())
    }

    /// Links whose collisions are meshes (replaced by small boxes in the simulator).
    pub fn mesh_collisions(&self) -> impl Iterator<Item = &str> {
        self.links
            .iter()
            .filter(|l| {
                l.collisions
                    .iter()
                    .any(|c| matches!(c.shape, Shape::Mesh { .. }))
            })
            .map(|l| l.name.as_str())
    }

    /// World pose of every link for joint angles `q` (actuated order) and a root pose.
    ///
    /// Written directly on the URDF data (origin · rotation about the axis, down
    /// the tree), independent of the simulator. Fails when `q` has the wrong length.
    pub fn forward_kinematics(
        &self,
        root_pose: &Isometry3<f64>,
        q: &[f64],
    ) -> Result<Vec<Isometry3<f64>>, DescriptionError> {
        if q.len() != self.dof() {
            return Err(DescriptionError::Invalid {
                what: "joint angles".into(),
                detail: format!("{} given, the robot has {} joints", q.len(), self.dof()),
            });
        }
        let mut angle = vec![0.0; self.joints.len()];
        for (&j, &qj) in self.actuated.iter().zip(q) {
            angle[j] = qj;
        }
        let mut poses = vec![Isometry3::identity(); self.links.len()];
        poses[self.root] = *root_pose;
        for &j in &self.topological {
            let joint = &self.joints[j];
            let motion = UnitQuaternion::from_axis_angle(&joint.axis, angle[j]);
            poses[joint.child] = poses[joint.parent] * joint.origin * motion;
        }
        Ok(poses)
    }
}

/// The root link and a parent-before-child order of the joints.
fn tree_order(links: &[Link], joints: &[Joint]) -> Result<(usize, Vec<usize>), DescriptionError> {
    let mut parent_joint = vec![None; links.len()];
    for (j, joint) in joints.iter().enumerate() {
        if parent_joint[joint.child].replace(j).is_some() {
            return Err(DescriptionError::NotATree(format!(
                "link `{}` has two parents",
                links[joint.child].name
            )));
        }
    }
    let roots: Vec<usize> = (0..links.len())
        .filter(|&l| parent_joint[l].is_none())
        .collect();
    let [root] = roots[..] else {
        let names: Vec<&str> = roots.iter().map(|&l| links[l].name.as_str()).collect();
        return Err(DescriptionError::NotATree(format!(
            "{} root links ({})",
            roots.len(),
            names.join(", ")
        )));
    };
    let mut order = Vec::with_capacity(joints.len());
    let mut frontier = vec![root];
    while let Some(link) = frontier.pop() {
        for (j, joint) in joints.iter().enumerate() {
            if joint.parent == link {
                order.push(j);
                frontier.push(joint.child);
            }
        }
    }
    if order.len() != joints.len() {
        return Err(DescriptionError::NotATree("a cycle of joints".into()));
    }
    Ok((root, order))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_g1_matches_the_fact_sheet() {
        let g1 = Description::g1();
        assert_eq!(g1.links.len(), 39);
        assert_eq!(g1.joints.len(), 38);
        assert_eq!(g1.dof(), 29);
        assert_eq!(g1.links[g1.root].name, "pelvis");
        assert!((g1.total_mass() - 33.34114).abs() < 1e-5);
        let names: Vec<&str> = g1.actuated_names().collect();
        let sdk: Vec<&str> = crate::JOINTS.iter().map(|j| j.name).collect();
        assert_eq!(names, sdk, "file order must be the SDK motor order");
        assert_eq!(g1.mesh_collisions().count(), 0);
        for (j, fact) in g1.actuated.iter().zip(crate::JOINTS.iter()) {
            let l = g1.joints[*j].limits;
            assert!((l.lower - fact.lower).abs() < 1e-9, "{}", fact.name);
            assert!((l.upper - fact.upper).abs() < 1e-9, "{}", fact.name);
            assert!((l.effort - fact.effort).abs() < 1e-9, "{}", fact.name);
        }
    }

    #[test]
    fn zero_pose_wrist_matches_mujoco() {
        // SOURCE.md: pelvis at z = 0.793, all joints 0 -> right_wrist_yaw_link at
        // (0.1998, -0.1487, 0.8882) (MuJoCo, 4 digits).
        let g1 = Description::g1();
        let root = Isometry3::translation(0.0, 0.0, 0.793);
        let poses = g1.forward_kinematics(&root, &[0.0; 29]).unwrap();
        let wrist = poses[g1.link_index("right_wrist_yaw_link").unwrap()].translation;
        let expected = Vector3::new(0.1998, -0.1487, 0.8882);
        assert!((wrist.vector - expected).amax() < 6e-5, "{wrist:?}");
    }

    #[test]
    fn bad_urdf_gives_typed_errors() {
        let err = Description::from_urdf_str("<robot", "x.urdf").unwrap_err();
        assert!(err.to_string().starts_with("x.urdf:"), "{err}");
        let two_roots = r#"<robot name="r"><link name="a"/><link name="b"/></robot>"#;
        assert!(matches!(
            Description::from_urdf_str(two_roots, "t"),
            Err(DescriptionError::NotATree(_))
        ));
        let prismatic = r#"<robot name="r"><link name="a"/><link name="b"/>
            <joint name="j" type="prismatic"><parent link="a"/><child link="b"/>
            <limit lower="0" upper="1" effort="1" velocity="1"/></joint></robot>"#;
        assert!(matches!(
            Description::from_urdf_str(prismatic, "t"),
            Err(DescriptionError::UnsupportedJoint { .. })
        ));
        let g1 = Description::g1();
        assert!(g1
            .forward_kinematics(&Isometry3::identity(), &[0.0; 3])
            .is_err());
    }

    /// Issue 23: `effort="nan"` or a negative effort reached `f64::clamp` in
    /// the simulator's PD and panicked.
    #[test]
    fn issue_23_nan_or_negative_effort_and_velocity_limits_are_refused() {
        for (effort, velocity) in [
            ("nan", "1"),
            ("-5", "1"),
            ("inf", "1"),
            ("1", "nan"),
            ("1", "-2"),
        ] {
            let urdf = format!(
                r#"<robot name="r"><link name="a"/><link name="b"/>
                <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
                <limit lower="0" upper="1" effort="{effort}" velocity="{velocity}"/></joint></robot>"#
            );
            let err = Description::from_urdf_str(&urdf, "t")
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("joint `j`") && err.contains("must be finite"),
                "{err}"
            );
        }
    }

    /// Issue 23: a URDF of 100,000 nested elements overflowed the stack.
    #[test]
    fn issue_23_deeply_nested_xml_is_refused_before_parsing() {
        let deep = format!("{}{}", "<a>".repeat(100_000), "</a>".repeat(100_000));
        let err = Description::from_urdf_str(&deep, "deep.urdf")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("deep.urdf") && err.contains("100000 deep"),
            "{err}"
        );
        assert_eq!(
            xml_depth("<?xml version=\"1.0\"?><!-- <x><y> --><r><l/><j><p/></j></r>"),
            2
        );
        assert!(xml_depth(g1_model_urdf()) <= 4);
    }

    fn g1_model_urdf() -> &'static str {
        include_str!("../models/g1_29dof_hitter.urdf")
    }

    fn one_link(link_body: &str) -> Result<Description, DescriptionError> {
        let urdf = format!(r#"<robot name="r"><link name="a">{link_body}</link></robot>"#);
        Description::from_urdf_str(&urdf, "t")
    }

    /// Issue 23: the mesh `scale` was ignored (a millimetre STL became a 100 m
    /// hull), and negative or NaN geometry and inertia and NaN origins passed.
    #[test]
    fn issue_23_geometry_inertia_and_origins_are_checked_and_mesh_scale_kept() {
        let mesh = one_link(
            r#"<collision><geometry><mesh filename="m.stl" scale="0.001 0.001 0.002"/></geometry></collision>"#,
        )
        .unwrap();
        match &mesh.links[0].collisions[0].shape {
            Shape::Mesh { scale, .. } => assert_eq!(*scale, Vector3::new(0.001, 0.001, 0.002)),
            other => panic!("{other:?}"),
        }
        for bad in [
            r#"<collision><geometry><mesh filename="m.stl" scale="-1 1 1"/></geometry></collision>"#,
            r#"<collision><geometry><box size="-1 1 1"/></geometry></collision>"#,
            r#"<collision><geometry><sphere radius="nan"/></geometry></collision>"#,
            r#"<collision><origin xyz="nan 0 0"/><geometry><sphere radius="0.1"/></geometry></collision>"#,
            r#"<inertial><mass value="1"/><inertia ixx="-1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>"#,
            r#"<inertial><origin xyz="0 inf 0"/><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>"#,
        ] {
            let err = one_link(bad).unwrap_err().to_string();
            assert!(err.contains("link `a`"), "{bad}: {err}");
        }
    }
}
