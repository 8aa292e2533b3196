//! The project's own G1 description against Unitree's official URDF.

use g1_sim::stand::{stand, Gains};
use g1_sim::{BaseMode, Description, ModelSource, SimConfig};
use hitter_tests::shared_dir;
use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};

fn official() -> Option<(Description, std::path::PathBuf)> {
    let path = shared_dir()?.join("robots/g1/g1_29dof_rev_1_0.urdf");
    Some((
        Description::from_urdf_file(&path).expect("official URDF reads"),
        path,
    ))
}

#[test]
fn forward_kinematics_match_the_official_urdf_to_1e6() {
    let Some((official, _)) = official() else {
        return;
    };
    let ours = Description::g1();
    assert_eq!(ours.links.len(), official.links.len());
    let names: Vec<&str> = ours.actuated_names().collect();
    let theirs: Vec<&str> = official.actuated_names().collect();
    assert_eq!(names, theirs);
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let mut worst = 0.0_f64;
    for _ in 0..500 {
        let q: Vec<f64> = ours
            .actuated
            .iter()
            .map(|&j| {
                let l = ours.joints[j].limits;
                rng.random_range(l.lower..=l.upper)
            })
            .collect();
        let root = Isometry3::new(
            Vector3::new(
                rng.random_range(-2.0..2.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-0.1..0.1),
            ),
            Vector3::new(0.0, 0.0, rng.random_range(-3.0..3.0)),
        );
        let a = ours.forward_kinematics(&root, &q).unwrap();
        let b = official.forward_kinematics(&root, &q).unwrap();
        for (link, (pa, pb)) in ours.links.iter().zip(a.iter().zip(&b)) {
            let other = official.link_index(&link.name).expect("same link names");
            assert_eq!(ours.link_index(&link.name), Some(other));
            worst = worst.max((pa.translation.vector - pb.translation.vector).norm());
            assert!(pa.rotation.angle_to(&pb.rotation) < 1e-9, "{}", link.name);
        }
    }
    assert!(worst < 1e-6, "largest link position difference {worst} m");
    // Masses and inertias are copied unchanged.
    for (a, b) in ours.links.iter().zip(&official.links) {
        assert_eq!(a.inertial, b.inertial, "{}", a.name);
    }
    for (a, b) in ours.joints.iter().zip(&official.joints) {
        assert_eq!(a.limits, b.limits, "{}", a.name);
        assert_eq!(a.axis, b.axis, "{}", a.name);
    }
}

#[test]
fn the_official_urdf_stands_in_the_simulator_with_mesh_hulls() {
    let Some((official, path)) = official() else {
        return;
    };
    assert!(official.mesh_collisions().count() >= 20);
    let mut config = SimConfig::default();
    config.robot.base = BaseMode::Floating;
    let r = stand(config, &ModelSource::Urdf(path), Gains::Standby, 3.0, false).unwrap();
    assert!(r.finite);
    assert!(r.pelvis_z_start - r.pelvis_z_min < 0.02, "{r:?}");
    assert!(r.max_limit_violation_rad < 1e-3, "{r:?}");
}

/// Issue 23: mesh load failures were collected and never shown. The official
/// URDF copied away from its meshes builds without those collision shapes and
/// says, per mesh, which one it could not read.
#[test]
fn issue_23_missing_meshes_are_reported_not_dropped() {
    let Some((_, path)) = official() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("g1.urdf");
    std::fs::copy(&path, &copy).unwrap();
    let config = SimConfig::default();
    let r = stand(config, &ModelSource::Urdf(copy), Gains::Standby, 0.1, false).unwrap();
    assert!(r.warnings.len() >= 20, "{:?}", r.warnings);
    assert!(
        r.warnings
            .iter()
            .all(|w| w.contains(".STL") || w.contains(".stl")),
        "{:?}",
        r.warnings
    );
    assert!(r.to_string().contains("warning: "), "{r}");
}
