use thiserror::Error;

/// Everything that can go wrong inside the pure algorithms.
#[derive(Debug, Error)]
pub enum FeatureError {
    /// A calibration value that cannot be used.
    #[error("calibration field `{field}`: {problem}")]
    Calibration {
        /// Dotted path of the field, e.g. `camera.fx` or `laser_planes[0].normal`.
        field: String,
        /// What is wrong and what was expected.
        problem: String,
    },
    /// An image whose size or content the algorithm cannot work on.
    #[error("image {width}x{height}: {problem}")]
    Image {
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
        /// What is wrong and what was expected.
        problem: String,
    },
    /// A parameter outside its valid range.
    #[error("parameter `{name}`: {problem}")]
    Param {
        /// Parameter name.
        name: &'static str,
        /// What is wrong and what was expected.
        problem: String,
    },
    /// The feature the method looks for is not in the data.
    #[error("{what} not found: {why}")]
    NotFound {
        /// The feature, e.g. `laser stripe` or `weld bead`.
        what: &'static str,
        /// Why the search failed.
        why: String,
    },
    /// The data do not determine what is asked (e.g. calibration boards all parallel).
    #[error("{what} cannot be determined: {why}")]
    Degenerate {
        /// What cannot be determined, e.g. `focal length`.
        what: &'static str,
        /// Why, and what would fix it.
        why: String,
    },
}

impl FeatureError {
    pub(crate) fn param(name: &'static str, problem: impl Into<String>) -> Self {
        Self::Param { name, problem: problem.into() }
    }

    pub(crate) fn not_found(what: &'static str, why: impl Into<String>) -> Self {
        Self::NotFound { what, why: why.into() }
    }

    pub(crate) fn degenerate(what: &'static str, why: impl Into<String>) -> Self {
        Self::Degenerate { what, why: why.into() }
    }

    pub(crate) fn calib(field: impl Into<String>, problem: impl Into<String>) -> Self {
        Self::Calibration { field: field.into(), problem: problem.into() }
    }
}
