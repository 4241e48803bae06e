//! The spot-weld failure-mode ensemble of papers/spot-weld-fsvm-2020.txt §6
//! (Fig. 16–17): three classifiers over groups of modes, two binary and one
//! three-class, each a set of fuzzy SVMs; the fuzzy inputs L1, L2, L3 are the
//! signed distances of a sample to each classifier's hyperplane (its gate,
//! group against the rest), passed through the membership
//! `μ(f) = 1 / (1 + e^{−2f})`; inside a group the modes are told apart by
//! one-against-one machines whose distances are fuzzified the same way. A
//! mode's vote is its group's `μ(L)` times its mean pairwise membership; the
//! mode with the largest vote wins.
//!
//! The grouping ([`DEFAULT_GROUPS`]) follows the features that separate the
//! modes: `imprint` {deformed, skidding}, the two modes whose imprint is
//! displaced and elongated (centre offset e, axis ratios, sheet
//! distortion); `clean` {normal, expulsion}, a concentric imprint with a
//! clean fusion zone, told apart by the spatter outside the outer contour;
//! `troughs` {blowhole, pitting, crack}, dark hollows inside the fusion
//! zone, told apart by their count, size and elongation.
//!
//! The model is one JSON document with a format version, the FNV-1a hash of
//! its training data, and an FNV-1a checksum of its own contents, so that a
//! file from another version or one edited after training is refused.

use serde::{Deserialize, Serialize};

use super::{BinaryFsvm, FsvmParams, ModelError, Result, Standardizer};

/// Format version of the model file.
pub const MODEL_VERSION: u32 = 1;
/// Slope of the fuzzy membership of a signed distance.
pub const FUZZY_SLOPE: f64 = 2.0;

/// A group of modes handled by one classifier.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroupSpec {
    /// Name.
    pub name: &'static str,
    /// Its modes.
    pub modes: &'static [&'static str],
}

/// The grouping of the seven failure modes (module doc).
pub const DEFAULT_GROUPS: [GroupSpec; 3] = [
    GroupSpec { name: "imprint", modes: &["deformed", "skidding"] },
    GroupSpec { name: "clean", modes: &["normal", "expulsion"] },
    GroupSpec { name: "troughs", modes: &["blowhole", "pitting", "crack"] },
];

/// One-against-one machine inside a group: positive for `modes[pos]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pair {
    /// Index of the +1 mode in the group.
    pub pos: usize,
    /// Index of the −1 mode in the group.
    pub neg: usize,
    /// The machine.
    pub svm: BinaryFsvm,
}

/// One classifier of the ensemble.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Group {
    /// Name.
    pub name: String,
    /// Its modes.
    pub modes: Vec<String>,
    /// Group against the rest: positive inside the group.
    pub gate: BinaryFsvm,
    /// One-against-one machines.
    pub pairs: Vec<Pair>,
}

/// The trained ensemble.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpotEnsemble {
    /// Format version ([`MODEL_VERSION`]).
    pub version: u32,
    /// FNV-1a 64 hash of the training features and labels.
    pub data_hash: String,
    /// FNV-1a 64 of the document with this field empty.
    pub checksum: String,
    /// Names of the features, in order.
    pub feature_names: Vec<String>,
    /// Training samples.
    pub samples: usize,
    /// The machines' parameters.
    pub params: FsvmParams,
    /// Standardisation of the features.
    pub scaler: Standardizer,
    /// The classifiers.
    pub groups: Vec<Group>,
}

/// The ensemble's answer on one sample.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Prediction {
    /// The winning mode.
    pub mode: String,
    /// Every mode's vote, in group order.
    pub votes: Vec<(String, f64)>,
    /// Signed distance to each group's hyperplane (the fuzzy inputs L1..L3).
    pub distances: Vec<(String, f64)>,
}

fn fnv1a(bytes: &[u8], mut h: u64) -> u64 {
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    h
}

const FNV_OFFSET: u64 = 0xCBF2_9CE4_8422_2325;

/// Hash of a training set: every feature's bits and every label, in order.
pub fn data_hash(x: &[Vec<f64>], labels: &[String]) -> String {
    let mut h = FNV_OFFSET;
    for (row, l) in x.iter().zip(labels) {
        for v in row {
            h = fnv1a(&v.to_bits().to_le_bytes(), h);
        }
        h = fnv1a(l.as_bytes(), h);
        h = fnv1a(&[0], h);
    }
    format!("{h:016x}")
}

fn mu(f: f64) -> f64 {
    1.0 / (1.0 + (-FUZZY_SLOPE * f).exp())
}

impl SpotEnsemble {
    /// Trains on raw feature rows and mode labels.
    pub fn train(
        x: &[Vec<f64>],
        labels: &[String],
        feature_names: &[&str],
        groups: &[GroupSpec],
        params: &FsvmParams,
    ) -> Result<Self> {
        params.validate()?;
        if x.len() != labels.len() || x.is_empty() {
            return Err(ModelError::Data(format!("{} feature rows and {} labels", x.len(), labels.len())));
        }
        if let Some((i, r)) = x.iter().enumerate().find(|(_, r)| r.len() != feature_names.len()) {
            return Err(ModelError::Data(format!(
                "sample {i} has {} features, expected {}",
                r.len(),
                feature_names.len()
            )));
        }
        if let Some((i, l)) =
            labels.iter().enumerate().find(|(_, l)| !groups.iter().any(|g| g.modes.contains(&l.as_str())))
        {
            return Err(ModelError::Data(format!("sample {i} has the mode `{l}`, which no group holds")));
        }
        for g in groups {
            for m in g.modes {
                if !labels.iter().any(|l| l == m) {
                    return Err(ModelError::Data(format!("no training sample of the mode `{m}`")));
                }
            }
        }
        let scaler = Standardizer::fit(x).ok_or_else(|| ModelError::Data("no samples".into()))?;
        let z: Vec<Vec<f64>> = x.iter().map(|r| scaler.transform(r)).collect();
        // Jobs: every gate, then every pair.
        let mut jobs: Vec<(usize, Option<(usize, usize)>)> = Vec::new();
        for (gi, g) in groups.iter().enumerate() {
            jobs.push((gi, None));
            for p in 0..g.modes.len() {
                for q in p + 1..g.modes.len() {
                    jobs.push((gi, Some((p, q))));
                }
            }
        }
        let run = |&(gi, pair): &(usize, Option<(usize, usize)>)| -> Result<BinaryFsvm> {
            let g = groups.get(gi).ok_or_else(|| ModelError::Data("group index".into()))?;
            let (xs, ys): (Vec<Vec<f64>>, Vec<f64>) = match pair {
                None => z
                    .iter()
                    .zip(labels)
                    .map(|(r, l)| (r.clone(), if g.modes.contains(&l.as_str()) { 1.0 } else { -1.0 }))
                    .unzip(),
                Some((p, q)) => {
                    let (mp, mq) = (g.modes.get(p).copied().unwrap_or(""), g.modes.get(q).copied().unwrap_or(""));
                    z.iter()
                        .zip(labels)
                        .filter(|(_, l)| l.as_str() == mp || l.as_str() == mq)
                        .map(|(r, l)| (r.clone(), if l.as_str() == mp { 1.0 } else { -1.0 }))
                        .unzip()
                }
            };
            BinaryFsvm::train(&xs, &ys, None, params)
        };
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(jobs.len()).max(1);
        let next = std::sync::atomic::AtomicUsize::new(0);
        let results: std::sync::Mutex<Vec<(usize, Result<BinaryFsvm>)>> = std::sync::Mutex::new(Vec::new());
        std::thread::scope(|scope| {
            for _ in 0..threads {
                scope.spawn(|| {
                    loop {
                        let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(job) = jobs.get(k) else { break };
                        let r = run(job);
                        if let Ok(mut all) = results.lock() {
                            all.push((k, r));
                        }
                    }
                });
            }
        });
        let mut results = results.into_inner().map_err(|_| ModelError::Data("a training thread failed".into()))?;
        results.sort_by_key(|(k, _)| *k);
        let mut machines = results.into_iter().map(|(_, r)| r);
        let mut out_groups = Vec::new();
        for (gi, g) in groups.iter().enumerate() {
            let gate = machines.next().ok_or_else(|| ModelError::Data("missing gate".into()))??;
            let mut pairs = Vec::new();
            for job in jobs.iter().filter(|(j, p)| *j == gi && p.is_some()) {
                let svm = machines.next().ok_or_else(|| ModelError::Data("missing pair".into()))??;
                if let (_, Some((pos, neg))) = job {
                    pairs.push(Pair { pos: *pos, neg: *neg, svm });
                }
            }
            out_groups.push(Group {
                name: g.name.into(),
                modes: g.modes.iter().map(|m| m.to_string()).collect(),
                gate,
                pairs,
            });
        }
        Ok(Self {
            version: MODEL_VERSION,
            data_hash: data_hash(x, labels),
            checksum: String::new(),
            feature_names: feature_names.iter().map(|s| s.to_string()).collect(),
            samples: x.len(),
            params: *params,
            scaler,
            groups: out_groups,
        })
    }

    /// Classifies one raw feature vector; `scratch` is reused between calls.
    pub fn predict_with(&self, features: &[f64], scratch: &mut Vec<f64>) -> Result<Prediction> {
        if features.len() != self.feature_names.len() {
            return Err(ModelError::FeatureCount { expected: self.feature_names.len(), found: features.len() });
        }
        if let Some((index, &value)) = features.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            let name = self.feature_names.get(index).cloned().unwrap_or_default();
            return Err(ModelError::Feature { index, name, value });
        }
        self.scaler.transform_into(features, scratch);
        let mut votes = Vec::new();
        let mut distances = Vec::new();
        for g in &self.groups {
            let l = g.gate.decision(scratch);
            distances.push((g.name.clone(), l));
            let n = g.modes.len();
            let mut m = vec![0.0; n];
            for p in &g.pairs {
                let f = mu(p.svm.decision(scratch));
                if let Some(x) = m.get_mut(p.pos) {
                    *x += f;
                }
                if let Some(x) = m.get_mut(p.neg) {
                    *x += 1.0 - f;
                }
            }
            for (mode, mi) in g.modes.iter().zip(&m) {
                let within = if n > 1 { mi / (n - 1) as f64 } else { 1.0 };
                votes.push((mode.clone(), mu(l) * within));
            }
        }
        let mode = votes
            .iter()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(m, _)| m.clone())
            .ok_or_else(|| ModelError::Data("the model has no modes".into()))?;
        Ok(Prediction { mode, votes, distances })
    }

    /// Classifies one raw feature vector.
    pub fn predict(&self, features: &[f64]) -> Result<Prediction> {
        self.predict_with(features, &mut Vec::new())
    }

    fn own_checksum(&self) -> Result<String> {
        let mut copy = self.clone();
        copy.checksum.clear();
        let text = serde_json::to_string(&copy).map_err(|e| ModelError::Json(e.to_string()))?;
        Ok(format!("{:016x}", fnv1a(text.as_bytes(), FNV_OFFSET)))
    }

    /// The model file's text, with its checksum.
    pub fn to_json(&self) -> Result<String> {
        let mut m = self.clone();
        m.checksum = self.own_checksum()?;
        let mut s = serde_json::to_string(&m).map_err(|e| ModelError::Json(e.to_string()))?;
        s.push('\n');
        Ok(s)
    }

    /// Reads a model file's text: checks the version, then the checksum.
    pub fn from_json(text: &str) -> Result<Self> {
        let v: serde_json::Value = serde_json::from_str(text).map_err(|e| ModelError::Json(e.to_string()))?;
        let found = v
            .get("version")
            .and_then(serde_json::Value::as_u64)
            .ok_or_else(|| ModelError::Json("no `version` field".into()))?;
        if found != u64::from(MODEL_VERSION) {
            return Err(ModelError::Version {
                found: u32::try_from(found).unwrap_or(u32::MAX),
                expected: MODEL_VERSION,
            });
        }
        let m: Self = serde_json::from_value(v).map_err(|e| ModelError::Json(e.to_string()))?;
        let expected = m.own_checksum()?;
        if expected != m.checksum {
            return Err(ModelError::Checksum { expected, found: m.checksum });
        }
        Ok(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toy() -> (Vec<Vec<f64>>, Vec<String>) {
        let modes = ["normal", "expulsion", "blowhole", "pitting", "deformed", "crack", "skidding"];
        let mut x = Vec::new();
        let mut y = Vec::new();
        for i in 0..70 {
            let k = i % 7;
            let jitter = ((i * 37) % 11) as f64 / 11.0 - 0.5;
            x.push((0..7).map(|d| if d == k { 2.0 + jitter } else { 0.3 * jitter }).collect());
            y.push(modes[k].to_string());
        }
        (x, y)
    }

    const NAMES: [&str; 7] = ["f0", "f1", "f2", "f3", "f4", "f5", "f6"];

    #[test]
    fn learns_round_trips_and_refuses_bad_files() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let (x, y) = toy();
        let m = SpotEnsemble::train(&x, &y, &NAMES, &DEFAULT_GROUPS, &FsvmParams::for_dim(7))?;
        for (row, l) in x.iter().zip(&y) {
            let p = m.predict(row)?;
            assert_eq!(&p.mode, l);
            assert_eq!(p.votes.len(), 7);
            assert_eq!(p.distances.len(), 3);
        }
        let text = m.to_json()?;
        let back = SpotEnsemble::from_json(&text)?;
        assert_eq!(back.predict(&x[3])?, m.predict(&x[3])?);
        assert_eq!(back.data_hash, data_hash(&x, &y));
        // Another version.
        let v2 = text.replacen("\"version\":1", "\"version\":2", 1);
        assert!(matches!(SpotEnsemble::from_json(&v2), Err(ModelError::Version { found: 2, expected: 1 })));
        // A changed data hash.
        let forged = text.replacen(&m.data_hash, "0000000000000000", 1);
        assert!(matches!(SpotEnsemble::from_json(&forged), Err(ModelError::Checksum { .. })));
        assert!(matches!(SpotEnsemble::from_json("{"), Err(ModelError::Json(_))));
        // A NaN feature, and a short vector.
        let mut bad = x[0].clone();
        bad[2] = f64::NAN;
        let e = m.predict(&bad);
        assert!(matches!(&e, Err(ModelError::Feature { index: 2, .. })), "{e:?}");
        assert!(e.map_err(|e| e.to_string()).err().is_some_and(|s| s.contains("f2")));
        assert!(matches!(m.predict(&x[0][..3]), Err(ModelError::FeatureCount { expected: 7, found: 3 })));
        // A mode no group holds.
        let mut y2 = y.clone();
        y2[0] = "melted".into();
        assert!(SpotEnsemble::train(&x, &y2, &NAMES, &DEFAULT_GROUPS, &FsvmParams::for_dim(7)).is_err());
        Ok(())
    }

    #[test]
    fn data_hash_changes_with_any_value() {
        let (x, y) = toy();
        let mut x2 = x.clone();
        x2[5][1] += 1e-12;
        assert_ne!(data_hash(&x, &y), data_hash(&x2, &y));
        assert_eq!(data_hash(&x, &y), data_hash(&x.clone(), &y.clone()));
    }
}
