//! # ball_data
//!
//! Readers for recorded ball trajectories, each converted to the hitter table
//! frame (origin at the centre of the table's top surface, x along the long
//! side, z up, SI units) with the ball flying toward -x, as the evaluation and
//! identification expect. Formats:
//!
//! | format | source | conversion |
//! |---|---|---|
//! | [`Format::Csv`] | the project's `t,x,y,z` contract | none (already table frame, recorded order) |
//! | [`Format::Tt3d`] | TT3D `Timestamp,X,Y,Z` (Y along the table) | t from 0; rotate 90° about z |
//! | [`Format::Spindoe`] | SpinDOE `t;x;y;z` + `index.csv` spin | rotate 90° about z (spin too); z + 0.023 m |
//! | [`Format::Mpi`] | MPI-IS `all_trajectories.csv` (launcher end at x=0, z above floor) | x' = 1.37 − x, y' = −y, z' = z − 0.74 |
//! | [`Format::Vicon`] | G1 lab mocap-bridge / RobotBridge3 logs | x − 1.365, z − 0.74; time from Vicon frames; cut at the first catch or hit |
//!
//! The constants come from each data set's SOURCE.md (measured bounce heights and
//! table calibration). Rows that fail to parse are errors naming the file and line.

mod error;
mod formats;
mod read;

pub use error::DataError;
pub use formats::Format;
pub use read::{parse_text, read_path, read_paths, read_tcsv};
