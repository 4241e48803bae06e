//! The one error type of the `motion` crate: every variant names the
//! parameter, field or input at fault and what was expected.

use thiserror::Error;

/// Everything that can go wrong in kinematics, reconstruction, planning or
/// control.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MotionError {
    /// A parameter or a field of a table (a D-H row, a gain, a step) is out of
    /// its range.
    #[error("{field}: {problem}")]
    Param {
        /// The parameter or field, as the user wrote it (`dh[2].a_mm`).
        field: String,
        /// What was wrong and what was expected.
        problem: String,
    },
    /// A pose cannot be reached by the arm (out of reach, or every branch
    /// outside the joint limits).
    #[error("pose out of reach: {reason}")]
    Unreachable {
        /// Why no joint solution exists.
        reason: String,
    },
    /// Inputs that must agree do not (profiles and poses in count or time, a
    /// rotation that is not one, too few profiles).
    #[error("{what}: {problem}")]
    Input {
        /// The input at fault (`poses.csv row 12`, `profile 7`).
        what: String,
        /// What was wrong and what was expected.
        problem: String,
    },
}

impl MotionError {
    /// A parameter or field error.
    pub fn param(field: impl Into<String>, problem: impl Into<String>) -> Self {
        Self::Param { field: field.into(), problem: problem.into() }
    }

    /// An input error.
    pub fn input(what: impl Into<String>, problem: impl Into<String>) -> Self {
        Self::Input { what: what.into(), problem: problem.into() }
    }
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, MotionError>;
