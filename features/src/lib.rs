//! weldsight's pure algorithms: image in, measurements out, no file I/O.
//!
//! Modules follow OpenCV's imgproc grouping: [`image`] (grey images, integral
//! image, Bradley–Roth threshold, connected components), [`stripe`] (laser line
//! extraction), [`signal`] (finite differences), [`fit`] (least-squares lines,
//! polynomials), [`camera`] (projection, distortion, triangulation, hand-eye),
//! and one module per inspection method ([`bead`], [`butt_joint`], [`nugget`],
//! [`narrow_butt`], [`multipass`], [`profile`]); [`texture`] holds GLCM / Hu
//! texture maps for comparison.

pub mod align_input;
pub mod bead;
pub mod butt_joint;
pub mod calib;
pub mod camera;
mod error;
pub mod fit;
pub mod image;
pub mod multipass;
pub mod narrow_butt;
pub mod nugget;
pub mod profile;
pub mod section;
pub mod signal;
pub mod stats;
pub mod stripe;
pub mod texture;

pub use error::FeatureError;

/// Result type of this crate.
pub type Result<T> = std::result::Result<T, FeatureError>;
