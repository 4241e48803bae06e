//! Information fusion (papers/multipass-fusion-zeng.txt §7, steps 4–5): for
//! each directional peak, the structured candidate with the largest second
//! derivative inside its confidence interval (none: the peak is dropped),
//! then non-maximum suppression of the chosen points at 50 px by their second
//! derivative.
//!
//! Contract: output columns sorted left to right, at least `nms_px` apart.

use super::directional::DirectionalPeak;
use super::structured::Candidate;
use crate::signal::peaks::non_maximum_suppression;

/// Steps 4–5: fuses `peaks` (A) and `candidates` (B) into `out` (C), as `(u, d2)`.
pub fn fuse(peaks: &[DirectionalPeak], candidates: &[Candidate], nms_px: f64, out: &mut Vec<(f64, f64)>) {
    out.clear();
    for p in peaks {
        let best =
            candidates.iter().filter(|c| c.u >= p.lo as f64 && c.u <= p.hi as f64).max_by(|a, b| a.d2.total_cmp(&b.d2));
        if let Some(c) = best {
            out.push((c.u, c.d2));
        }
    }
    // Two peaks may pick one candidate: NMS keeps it once.
    non_maximum_suppression(out, nms_px);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fusion_by_hand() {
        let peaks = [
            DirectionalPeak { u: 100, value: 9.0, lo: 80, hi: 130 },
            DirectionalPeak { u: 300, value: 5.0, lo: 280, hi: 320 },
            DirectionalPeak { u: 500, value: 7.0, lo: 470, hi: 520 },
            DirectionalPeak { u: 530, value: 6.0, lo: 505, hi: 560 },
        ];
        let cands = [
            Candidate { u: 90.0, d2: 1.0 },
            Candidate { u: 120.0, d2: 3.0 },
            Candidate { u: 400.0, d2: 9.0 },
            Candidate { u: 510.0, d2: 2.0 },
            Candidate { u: 540.0, d2: 1.5 },
        ];
        let mut out = Vec::new();
        fuse(&peaks, &cands, 50.0, &mut out);
        // Peak 300 has no candidate; 500 and 530 pick 510 and 540, 30 px apart: 510 wins.
        assert_eq!(out, vec![(120.0, 3.0), (510.0, 2.0)]);
    }
}
