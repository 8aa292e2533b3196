//! Cross-crate tests of hitter-rs. What each file covers:
//!
//! | file | covers |
//! |---|---|
//! | `robot_model.rs` | the project's G1 description against Unitree's official URDF (forward kinematics to 1e-6 m, masses, limits); the official URDF with mesh collisions standing in the simulator |
//! | `fuzz_corpus.rs` | every input of the fuzz corpora (`fuzz/corpus/<target>/`) through its fuzz target's body ([`fuzz_bodies`]), and a bounded run of seeded random mutations of them: no panic, abort or hang |
//! | `legs.rs` | holosoma's locomotion policy (fetched by `scripts/fetch-policy`) walking on `g1_sim`'s floating base, and a floating-base session deterministic per seed |
//! | `real_data.rs` | every recording in `../shared/data/ball`: readers and frame conversion, estimator never NaN, per-data-set prediction accuracy (HITTER Fig. 3 at 0.3 s), identification |
//!
//! Tests that need `../shared` skip with a message when it is absent, unless
//! `HITTER_REQUIRE_SHARED=1` (set by `.ci/run`), which turns the skip into a failure.

pub mod fuzz_bodies;

use std::path::PathBuf;

/// The shared data folder beside the repository, if present.
pub fn shared_dir() -> Option<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("..")
        .join("shared");
    let dir = std::env::var_os("HITTER_SHARED")
        .map(PathBuf::from)
        .unwrap_or(root);
    if dir.join("data").join("ball").is_dir() {
        return Some(dir);
    }
    if std::env::var("HITTER_REQUIRE_SHARED").is_ok_and(|v| v == "1") {
        panic!(
            "HITTER_REQUIRE_SHARED=1 but {} has no data/ball folder",
            dir.display()
        );
    }
    eprintln!(
        "SKIPPED: {} not found (set HITTER_SHARED to the shared/ folder to run this test)",
        dir.display()
    );
    None
}

/// holosoma's locomotion policy as `scripts/fetch-policy` leaves it, if
/// present; tests that need it skip with a message, unless
/// `HITTER_REQUIRE_POLICY=1` (set by `.ci/run`, which fetches it).
pub fn locomotion_policy() -> Option<PathBuf> {
    let path = policy_runtime::locomotion::holosoma_policy_path();
    if path.is_file() {
        return Some(path);
    }
    if std::env::var("HITTER_REQUIRE_POLICY").is_ok_and(|v| v == "1") {
        panic!(
            "HITTER_REQUIRE_POLICY=1 but {} is missing (scripts/fetch-policy fetches it)",
            path.display()
        );
    }
    eprintln!(
        "SKIPPED: {} not found (run scripts/fetch-policy)",
        path.display()
    );
    None
}

/// A data set of `shared/data/ball`: its folder or file, and the expected trajectory count.
pub struct DataSet {
    pub name: &'static str,
    pub path: &'static str,
    pub min_trajectories: usize,
}

/// Every recorded data set.
pub const DATA_SETS: [DataSet; 4] = [
    DataSet {
        name: "tt3d",
        path: "cogsys-tt3d/3D_gt",
        min_trajectories: 99,
    },
    DataSet {
        name: "spindoe",
        path: "cogsys-spindoe/trajectories",
        min_trajectories: 129,
    },
    DataSet {
        name: "mpi",
        path: "mpi-isr-ball-prediction/all_trajectories.csv",
        min_trajectories: 88,
    },
    DataSet {
        name: "vicon",
        path: "pingpong-g1-vicon/raw",
        min_trajectories: 9,
    },
];

/// Reads one data set.
pub fn load(shared: &std::path::Path, set: &DataSet) -> Vec<ball_model::Trajectory> {
    let path = shared.join("data").join("ball").join(set.path);
    ball_data::read_path(&path, None).unwrap_or_else(|e| panic!("{}: {e}", set.name))
}
