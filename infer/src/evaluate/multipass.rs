//! Multi-pass border accuracy: each frame set's borders matched to its
//! sidecar's truth (`borders_u_px`, `borders_mm`), one detection per truth
//! border within [`MATCH_PX`] columns; recall, false borders and 3-D errors.

use std::path::Path;

use data::truth::MultipassTruth;
use serde::Serialize;

use crate::multipass::MultipassResult;
use crate::record::Record;

/// A detection matches a truth border within this many columns.
pub const MATCH_PX: f64 = 25.0;

/// Border accuracy of records against their frames' sidecar truth.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct BorderScore {
    /// Frame sets scored (failed sets count their truth as missed).
    pub sets: usize,
    /// Frame sets whose record failed.
    pub failed: usize,
    /// Truth borders.
    pub truth: usize,
    /// Detected borders.
    pub detected: usize,
    /// Detections matched to a truth border within [`MATCH_PX`].
    pub matched: usize,
    /// 3-D errors of the matched borders (mm), sorted.
    pub errors_mm: Vec<f64>,
}

/// The truth of the frame that closed a record's set; `None` when it has
/// none, an error naming the sidecar and key when it is malformed.
fn truth_of(capture: &str) -> crate::Result<Option<MultipassTruth>> {
    Ok(data::capture::load_truth::<MultipassTruth>(Path::new(capture))?)
}

impl BorderScore {
    /// Scores `records` (from [`crate::multipass::track_dir`]); records whose
    /// frames carry no truth are skipped, a malformed truth is an error.
    pub fn of(records: &[Record<MultipassResult>]) -> crate::Result<Self> {
        let mut pairs: Vec<(Option<&MultipassResult>, MultipassTruth)> = Vec::with_capacity(records.len());
        for r in records {
            if let Some(t) = truth_of(r.capture())? {
                pairs.push((r.value(), t));
            }
        }
        Ok(Self::of_pairs(&pairs))
    }

    /// Scores `(detected, truth)` pairs; `None` for a failed set.
    pub fn of_pairs(pairs: &[(Option<&MultipassResult>, MultipassTruth)]) -> Self {
        let mut s = Self::default();
        for (detected, t) in pairs {
            s.sets += 1;
            // A border outside the image (`null`) cannot be seen, so it is not counted.
            let tu: Vec<(usize, f64)> =
                t.borders_u_px.iter().enumerate().filter_map(|(i, u)| u.map(|u| (i, u))).collect();
            s.truth += tu.len();
            let Some(d) = detected else {
                s.failed += 1;
                continue;
            };
            s.detected += d.borders_u_px.len();
            let mut used = vec![false; d.borders_u_px.len()];
            for &(i, u) in &tu {
                let best = d
                    .borders_u_px
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| !used.get(*j).copied().unwrap_or(true))
                    .min_by(|a, b| (a.1 - u).abs().total_cmp(&(b.1 - u).abs()));
                if let Some((j, &du)) = best
                    && (du - u).abs() < MATCH_PX
                    && let (Some(Some(p)), Some(q)) = (d.borders_mm.get(j), t.borders_mm.get(i))
                {
                    if let Some(x) = used.get_mut(j) {
                        *x = true;
                    }
                    s.matched += 1;
                    s.errors_mm.push(p.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt());
                }
            }
        }
        s.errors_mm.sort_by(f64::total_cmp);
        s
    }

    /// Matched detections over truth borders.
    pub fn recall(&self) -> f64 {
        self.matched as f64 / self.truth.max(1) as f64
    }

    /// Unmatched detections over detections.
    pub fn false_fraction(&self) -> f64 {
        (self.detected - self.matched) as f64 / self.detected.max(1) as f64
    }

    /// A one-line summary: median and max error, recall, false borders.
    pub fn line(&self) -> String {
        let err = match (self.errors_mm.get(self.errors_mm.len() / 2), self.errors_mm.last()) {
            (Some(med), Some(max)) => format!("3-D error median {med:.3} mm, max {max:.3} mm"),
            _ => "3-D error: none matched".to_string(),
        };
        format!(
            "{} sets ({} failed), {} borders: {err}; recall {:.1} %, false borders {:.1} %",
            self.sets,
            self.failed,
            self.truth,
            100.0 * self.recall(),
            100.0 * self.false_fraction()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::multipass::StepUs;

    fn detected(u: &[f64], mm: &[Option<[f64; 3]>]) -> MultipassResult {
        MultipassResult {
            sequence: 8,
            borders_u_px: u.to_vec(),
            borders_v_px: vec![240.0; u.len()],
            borders_mm: mm.to_vec(),
            layer_hint: vec![0; u.len()],
            pass_height_mm: Vec::new(),
            step_us: StepUs { denoise: 0.0, directional: 0.0, structured: 0.0, fusion: 0.0 },
            elapsed_us: 1,
        }
    }

    /// Hand-computed: two truth borders, one matched 0.5 mm off in 3-D
    /// (0.3, 0.4, 0), one detection 40 px away (a false border), and a
    /// failed set whose two borders are missed.
    #[test]
    fn matches_recall_and_false_borders_by_hand() {
        let t = MultipassTruth {
            borders_u_px: vec![Some(100.0), Some(300.0), None],
            borders_mm: vec![[0.0, 0.0, 50.0], [9.0, 0.0, 50.0], [20.0, 0.0, 50.0]],
        };
        let d = detected(&[103.0, 340.0], &[Some([0.3, 0.4, 50.0]), Some([9.0, 0.0, 50.0])]);
        let s = BorderScore::of_pairs(&[(Some(&d), t.clone()), (None, t)]);
        assert_eq!((s.sets, s.failed, s.truth, s.detected, s.matched), (2, 1, 4, 2, 1));
        assert_eq!(s.errors_mm.len(), 1);
        assert!((s.errors_mm[0] - 0.5).abs() < 1e-12);
        assert!((s.recall() - 0.25).abs() < 1e-12);
        assert!((s.false_fraction() - 0.5).abs() < 1e-12);
        assert!(s.line().contains("recall 25.0 %, false borders 50.0 %"), "{}", s.line());
    }

    /// A detection is matched once: two truth borders near one detection give one match.
    #[test]
    fn a_detection_matches_one_truth_border() {
        let t = MultipassTruth {
            borders_u_px: vec![Some(100.0), Some(110.0)],
            borders_mm: vec![[0.0; 3], [1.0, 0.0, 0.0]],
        };
        let d = detected(&[105.0], &[Some([0.0; 3])]);
        let s = BorderScore::of_pairs(&[(Some(&d), t)]);
        assert_eq!(s.matched, 1);
        assert_eq!(
            s.line(),
            "1 sets (0 failed), 2 borders: 3-D error median 0.000 mm, max 0.000 mm; recall 50.0 %, false borders 0.0 %"
        );
    }

    #[test]
    fn no_match_reads_none_matched_not_nan() {
        let s = BorderScore::default();
        assert!(s.line().contains("none matched") && !s.line().contains("NaN"), "{}", s.line());
    }
}
