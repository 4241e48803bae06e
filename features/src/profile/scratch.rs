//! Scratch buffers of the profile segmentation, kept by the caller across
//! profiles ([`ProfileSegmenter`]), and the allocation-free versions of the
//! generic kernels it uses: noise σ and running median. Each equals its
//! reference in `signal::noise` bit for bit (proptests below). (The
//! candidate scan with golden section, `fit::minimize_scan_golden`, does
//! not allocate on the segmentation's sorted candidates.)
//!
//! Contract: a warm [`ProfileSegmenter`] (one that has segmented a profile
//! taking the same path before) does not allocate on a profile it segments;
//! an error message may.

use super::hinge::SUF;
use super::{ProfileParams, ProfileSegmentation};
use crate::Result;
use crate::stats::median;

/// Buffers lent to the segmentation's steps: a step takes what it needs and
/// gives it back, emptied but with its capacity, once done (on errors too).
#[derive(Debug, Default, Clone)]
pub(super) struct Pool {
    /// `f64` buffers.
    pub(super) f64s: Shelf<f64>,
    /// Point buffers.
    pub(super) pts: Shelf<[f64; 2]>,
    /// Index buffers.
    pub(super) idx: Shelf<usize>,
    /// Buffers of hinge running sums.
    pub(super) cum: Shelf<[f64; 7]>,
    /// Buffers of hinge suffix sums.
    pub(super) suf: Shelf<[f64; SUF]>,
}

/// The emptied buffers of one element type in a [`Pool`].
#[derive(Debug, Clone)]
pub(super) struct Shelf<T>(Vec<Vec<T>>);

impl<T> Default for Shelf<T> {
    fn default() -> Self {
        Self(Vec::new())
    }
}

impl<T> Shelf<T> {
    /// An empty buffer (one given back before, with its capacity, when there is one).
    pub(super) fn take(&mut self) -> Vec<T> {
        self.0.pop().unwrap_or_default()
    }

    /// Gives a buffer back.
    pub(super) fn put(&mut self, mut v: Vec<T>) {
        v.clear();
        self.0.push(v);
    }
}

/// A profile segmenter that keeps its scratch buffers between profiles, for a
/// profiler's stream (a seam of 500–2,000 profiles per second): once warm it
/// segments without allocating. Gives the same results as
/// [`super::segment_profile`], which makes a fresh one per call.
#[derive(Debug, Default, Clone)]
pub struct ProfileSegmenter {
    pool: Pool,
}

impl ProfileSegmenter {
    /// A segmenter with empty buffers (they grow on the first profiles).
    pub fn new() -> Self {
        Self::default()
    }

    /// Segments an ordered laser profile into A, C, E, D, B and measures the
    /// weld, as [`super::segment_profile`] (its errors too).
    pub fn segment(&mut self, points: &[Option<[f64; 2]>], p: &ProfileParams) -> Result<ProfileSegmentation> {
        super::segment_with(points, p, &mut self.pool)
    }
}

pub(super) use crate::signal::noise::noise_sigma_in;

/// Longest running-median window [`running_median_in`] takes on the stack.
const MAX_MEDIAN_WINDOW: usize = 15;

/// [`crate::signal::noise::running_median`] of `v` over `2·half + 1` samples
/// into `out` (`half` at most 7).
pub(super) fn running_median_in(v: &[f64], half: usize, out: &mut Vec<f64>) {
    out.clear();
    let mut buf = [0.0; MAX_MEDIAN_WINDOW];
    let half = half.min(MAX_MEDIAN_WINDOW / 2);
    out.extend((0..v.len()).map(|i| {
        let lo = i.saturating_sub(half);
        let hi = (i + half + 1).min(v.len());
        let src = v.get(lo..hi).unwrap_or(&[]);
        let win = buf.get_mut(..src.len()).unwrap_or(&mut []);
        win.copy_from_slice(src);
        median(win).unwrap_or(0.0)
    }));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::signal::noise::{noise_sigma, running_median};
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn noise_and_running_median_equal_the_reference(
            zs in proptest::collection::vec(-1.0f64..1.0, 0..200),
            repeat_x in proptest::bool::ANY,
            half in 0usize..5,
        ) {
            let pts: Vec<[f64; 2]> =
                zs.iter().enumerate().map(|(k, z)| [if repeat_x { (k / 2) as f64 } else { k as f64 * 0.1 }, *z]).collect();
            let mut buf = vec![7.0];
            prop_assert_eq!(noise_sigma_in(&pts, &mut buf).to_bits(), noise_sigma(&pts).to_bits());
            running_median_in(&zs, half, &mut buf);
            prop_assert_eq!(&buf, &running_median(&zs, half));
        }
    }
}
