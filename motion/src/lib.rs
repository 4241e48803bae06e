//! weldsight's motion layer: what happens when the camera is on a robot or a
//! stage. Robot kinematics (D-H forward and inverse, the camera standoff pose),
//! the weld reconstructed in 3-D from a buffer of profiles and robot poses, the
//! grinding path over it, and the seam-tracking control loop.
//!
//! Depends on `features` only (poses, fits) and does no I/O: files are read and
//! written by `infer::motion`.

pub mod bspline;
pub mod dh;
pub mod error;
pub mod grind;
pub mod ik;
pub mod pid;
pub mod reconstruct;
pub mod seam_frame;
pub mod standoff;
pub mod tracking;

pub use error::{MotionError, Result};
