//! Recorded ball trajectories in the table frame.

use crate::params::Table;
use nalgebra::Vector3;

/// One recorded sample: time (s) and ball centre (m, table frame). NaN marks an
/// invalid sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub t: f64,
    pub p: Vector3<f64>,
}

impl Sample {
    pub fn new(t: f64, p: [f64; 3]) -> Self {
        Self {
            t,
            p: Vector3::from(p),
        }
    }
    /// True when time and position are finite.
    pub fn is_valid(&self) -> bool {
        self.t.is_finite() && self.p.iter().all(|x| x.is_finite())
    }
}

/// A recorded trajectory, in recorded order, converted to the table frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    /// Where it came from (file and index), for messages.
    pub name: String,
    /// Samples in recorded order (may contain invalid rows).
    pub samples: Vec<Sample>,
    /// Measured spin in the table frame, rad/s, when the recording has it.
    pub spin: Option<Vector3<f64>>,
    /// The table it was recorded on, when its reader knows it differs from
    /// the standard one (SpinDOE's launcher set-up had no net); `None`: a
    /// standard table with a net. Evaluation predicts with it.
    pub table: Option<Table>,
}

impl Trajectory {
    /// Valid samples only, with strictly increasing times (later duplicates dropped).
    pub fn clean_samples(&self) -> Vec<Sample> {
        let mut out: Vec<Sample> = Vec::with_capacity(self.samples.len());
        for s in self.samples.iter().filter(|s| s.is_valid()) {
            if out.last().is_none_or(|l| s.t > l.t) {
                out.push(*s);
            }
        }
        out
    }

    /// Rotates the trajectory (and spin) by 180° about z when its overall motion
    /// is toward +x, so that it flies toward -x (toward our robot).
    pub fn orient_toward_negative_x(&mut self) {
        let clean = self.clean_samples();
        let (Some(first), Some(last)) = (clean.first(), clean.last()) else {
            return;
        };
        if last.p.x > first.p.x {
            let flip = |v: &mut Vector3<f64>| {
                v.x = -v.x;
                v.y = -v.y;
            };
            self.samples.iter_mut().for_each(|s| flip(&mut s.p));
            if let Some(w) = self.spin.as_mut() {
                flip(w);
            }
        }
    }
}
