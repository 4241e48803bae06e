//! Training and evaluation of the spot-weld failure-mode ensemble
//! ([`models::fsvm::ensemble`]) on a directory of nugget captures: features
//! by [`features::nugget`], the label from the sidecar's
//! `truth.failure_mode` (else the dataset's label). A dataset label that is
//! not one of the seven modes is an error naming the manifest line; captures
//! whose features cannot be extracted are reported and left out, never
//! guessed.
//!
//! The evaluation measures the paper's robustness claim: accuracy of the FSVM
//! and of the plain SVM (every membership 1) against injected label noise
//! (a share of the training labels replaced by another mode, seeded) and
//! against salt-and-pepper noise in the images (a share of pixels set to
//! black or white, seeded, in training and test images alike).

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use infer::progress::{NoProgress, Progress, Ticker};

use data::capture::{NuggetTruth, load_capture, sidecar_path};
use data::dataset::{Dataset, SplitParams};
use features::image::{FULL_SCALE, GrayImage};
use features::nugget::{FEATURE_NAMES, N_FEATURES, NuggetParams, NuggetScratch, measure_nugget};
use models::fsvm::ensemble::{DEFAULT_GROUPS, SpotEnsemble};
use models::fsvm::{FsvmParams, Membership};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub use infer::evaluate::metrics::Confusion;
pub use infer::report::spot::SpotReport;

use crate::TrainError;

/// Result type of this module (the crate's one error enum).
pub type Result<T> = std::result::Result<T, TrainError>;

/// One capture's features, or why it has none.
#[derive(Debug, Clone)]
pub struct SpotSample {
    /// The image.
    pub path: PathBuf,
    /// Its failure mode.
    pub label: String,
    /// The features, or the error sentence.
    pub features: std::result::Result<[f64; N_FEATURES], String>,
}

/// Sets a share `density` of pixels to black or white (seeded).
pub fn salt_and_pepper(img: &mut GrayImage, density: f64, rng: &mut ChaCha8Rng) {
    if !(density > 0.0) {
        return;
    }
    for p in img.data_mut() {
        if rng.random::<f64>() < density {
            *p = if rng.random::<bool>() { FULL_SCALE } else { 0 };
        }
    }
}

/// Extracts the features of every capture of a dataset directory (all splits).
/// `noise`: salt-and-pepper density and seed applied to each image first.
pub fn extract_dir(dir: &Path, params: &NuggetParams, noise: Option<(f64, u64)>) -> Result<Vec<SpotSample>> {
    extract_dir_with(dir, params, noise, &NoProgress)
}

/// [`extract_dir`], reporting one step per capture.
pub fn extract_dir_with(
    dir: &Path,
    params: &NuggetParams,
    noise: Option<(f64, u64)>,
    progress: &dyn Progress,
) -> Result<Vec<SpotSample>> {
    let ds = Dataset::open(dir, &SplitParams::default())?;
    ds.check_labels(&data::sim::nugget::MODES)?;
    let jobs: Vec<(PathBuf, String)> = ds.samples.iter().map(|s| (s.path.clone(), s.label.clone())).collect();
    let what = dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into_owned());
    let tick = Ticker::new(progress, &format!("features of {what}"), jobs.len());
    let next = AtomicUsize::new(0);
    let out: Mutex<Vec<(usize, SpotSample)>> = Mutex::new(Vec::with_capacity(jobs.len()));
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(jobs.len()).max(1);
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| {
                let mut scratch = NuggetScratch::new();
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some((path, label)) = jobs.get(i) else { break };
                    let mut label = label.clone();
                    let features = load_capture(path).map_err(|e| e.to_string()).and_then(|mut c| {
                        if let Some(s) = &c.sidecar
                            && let Some(t) =
                                s.truth_as::<NuggetTruth>(&sidecar_path(path)).map_err(|e| e.to_string())?
                        {
                            label = t.failure_mode;
                        }
                        if let Some((density, seed)) = noise {
                            let mut rng = ChaCha8Rng::seed_from_u64(seed);
                            rng.set_stream(i as u64 + 1);
                            salt_and_pepper(&mut c.image, density, &mut rng);
                        }
                        measure_nugget(&c.image, params, &mut scratch).map(|m| m.features).map_err(|e| e.to_string())
                    });
                    if let Ok(mut all) = out.lock() {
                        all.push((i, SpotSample { path: path.clone(), label, features }));
                    }
                    tick.tick();
                }
            });
        }
    });
    let mut all = out
        .into_inner()
        .map_err(|_| TrainError::Dataset { path: dir.to_path_buf(), problem: "a feature thread failed".into() })?;
    all.sort_by_key(|(i, _)| *i);
    Ok(all.into_iter().map(|(_, s)| s).collect())
}

/// Rows and labels of the samples that have features.
pub fn usable(samples: &[SpotSample]) -> (Vec<Vec<f64>>, Vec<String>) {
    samples.iter().filter_map(|s| s.features.as_ref().ok().map(|f| (f.to_vec(), s.label.clone()))).unzip()
}

/// Default machine parameters for the nugget features.
pub fn default_params() -> FsvmParams {
    FsvmParams::for_dim(N_FEATURES)
}

/// Trains the ensemble on feature rows.
pub fn train_rows(x: &[Vec<f64>], labels: &[String], params: &FsvmParams) -> Result<SpotEnsemble> {
    Ok(SpotEnsemble::train(x, labels, &FEATURE_NAMES, &DEFAULT_GROUPS, params)?)
}

/// Replaces a share `rate` of the labels by another mode (seeded).
pub fn inject_label_noise(labels: &[String], rate: f64, seed: u64) -> Vec<String> {
    let modes: Vec<&str> = DEFAULT_GROUPS.iter().flat_map(|g| g.modes.iter().copied()).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    labels
        .iter()
        .map(|l| {
            if rng.random::<f64>() < rate {
                let others: Vec<&&str> = modes.iter().filter(|m| **m != l.as_str()).collect();
                let k = rng.random_range(0..others.len().max(1));
                others.get(k).map_or_else(|| l.clone(), |m| m.to_string())
            } else {
                l.clone()
            }
        })
        .collect()
}

/// The modes in report order.
pub fn modes() -> Vec<String> {
    data::sim::nugget::MODES.iter().map(|m| m.to_string()).collect()
}

/// The confusion matrix over [`modes`] of `model` on rows with known
/// labels; a label or prediction outside the modes is not counted.
pub fn confusion_of(model: &SpotEnsemble, x: &[Vec<f64>], labels: &[String]) -> Result<Confusion> {
    let mut c = Confusion::new(modes());
    let mut scratch = Vec::new();
    for (row, l) in x.iter().zip(labels) {
        let p = model.predict_with(row, &mut scratch)?;
        c.add_named(l, &p.mode);
    }
    Ok(c)
}

pub use infer::report::spot::NoisePoint;

/// The FSVM and the plain SVM (every membership 1) trained on the same
/// rows, and their accuracy on the test rows at noise `level`.
fn noise_point(
    level: f64,
    train: (&[Vec<f64>], &[String]),
    test: (&[Vec<f64>], &[String]),
    params: &FsvmParams,
) -> Result<NoisePoint> {
    let plain = FsvmParams { membership: Membership::None, ..*params };
    let f = train_rows(train.0, train.1, params)?;
    let s = train_rows(train.0, train.1, &plain)?;
    Ok(NoisePoint {
        level,
        fsvm: confusion_of(&f, test.0, test.1)?.accuracy(),
        svm: confusion_of(&s, test.0, test.1)?.accuracy(),
    })
}

/// Accuracy of FSVM and plain SVM trained with label noise, on clean test rows.
pub fn label_noise_curve(
    train: (&[Vec<f64>], &[String]),
    test: (&[Vec<f64>], &[String]),
    levels: &[f64],
    params: &FsvmParams,
    seed: u64,
) -> Result<Vec<NoisePoint>> {
    levels
        .iter()
        .map(|&level| noise_point(level, (train.0, &inject_label_noise(train.1, level, seed)), test, params))
        .collect()
}

/// Accuracy of FSVM and plain SVM with salt-and-pepper noise in every
/// image, reporting the feature extraction of each level on `progress`.
pub fn salt_pepper_curve(
    train_dir: &Path,
    test_dir: &Path,
    levels: &[f64],
    nugget: &NuggetParams,
    params: &FsvmParams,
    seed: u64,
    progress: &dyn Progress,
) -> Result<Vec<NoisePoint>> {
    levels
        .iter()
        .map(|&level| {
            let (xtr, ytr) = usable(&extract_dir_with(train_dir, nugget, Some((level, seed)), progress)?);
            let (xte, yte) = usable(&extract_dir_with(test_dir, nugget, Some((level, seed ^ 0x5EED)), progress)?);
            noise_point(level, (&xtr, &ytr), (&xte, &yte), params)
        })
        .collect()
}

/// Label-noise levels of the evaluation (share of training labels replaced).
pub const LABEL_NOISE: [f64; 4] = [0.0, 0.05, 0.1, 0.2];
/// Salt-and-pepper densities of the evaluation (share of pixels).
pub const SALT_PEPPER: [f64; 4] = [0.0, 0.01, 0.02, 0.05];

/// What [`train_dir`] did.
#[derive(Debug)]
pub struct TrainedSpot {
    /// The trained ensemble (also written to the model file).
    pub model: SpotEnsemble,
    /// Captures trained on.
    pub samples: usize,
    /// Captures left out (no features), with the reason.
    pub skipped: Vec<(PathBuf, String)>,
    /// Seconds in all (features, SMO, writing).
    pub seconds: f64,
    /// Seconds of the SMO training alone.
    pub smo_seconds: f64,
}

/// Trains the ensemble on a directory of nugget captures (`train spot`)
/// and writes the model file atomically. No usable capture is an error.
pub fn train_dir(data: &Path, out: &Path, progress: &dyn Progress) -> Result<TrainedSpot> {
    let t = std::time::Instant::now();
    let samples = extract_dir_with(data, &NuggetParams::default(), None, progress)?;
    let skipped: Vec<_> =
        samples.iter().filter_map(|s| s.features.as_ref().err().map(|e| (s.path.clone(), e.clone()))).collect();
    let (x, y) = usable(&samples);
    if x.is_empty() {
        return Err(TrainError::Dataset {
            path: data.to_path_buf(),
            problem: "no capture gave features; expected nugget captures".into(),
        });
    }
    let t_train = std::time::Instant::now();
    let model = train_rows(&x, &y, &default_params())?;
    let smo_seconds = t_train.elapsed().as_secs_f64();
    let text = model.to_json()?;
    data::write_atomic(out, text.as_bytes()).map_err(|source| TrainError::Write {
        what: "model",
        path: out.to_path_buf(),
        source,
    })?;
    Ok(TrainedSpot { model, samples: x.len(), skipped, seconds: t.elapsed().as_secs_f64(), smo_seconds })
}

impl TrainedSpot {
    /// The lines `train spot` prints: one per skipped capture, then the summary.
    pub fn summary(&self, out: &Path) -> String {
        let mut s = String::new();
        for (p, e) in &self.skipped {
            s.push_str(&format!("skipped {}: {e}\n", p.display()));
        }
        s.push_str(&format!(
            "trained on {} captures ({} skipped) in {:.2} s (SMO {:.2} s); model {} (data hash {})\n",
            self.samples,
            self.skipped.len(),
            self.seconds,
            self.smo_seconds,
            out.display(),
            self.model.data_hash
        ));
        s
    }
}

/// Evaluates a model on a labelled directory (`evaluate spot`); with a
/// training directory, also the plain SVM trained on it and the noise
/// curves ([`LABEL_NOISE`], [`SALT_PEPPER`], seeded by `seed`). Writes the
/// HTML report to `report` when asked.
pub fn evaluate_spot(
    model: &Path,
    data: &Path,
    train_dir: Option<&Path>,
    report: Option<&Path>,
    seed: u64,
    progress: &dyn Progress,
) -> Result<SpotReport> {
    let m = infer::spot::load_model(model)?;
    let nugget = NuggetParams::default();
    let samples = extract_dir_with(data, &nugget, None, progress)?;
    let failed = samples.iter().filter(|s| s.features.is_err()).count();
    let (x, y) = usable(&samples);
    let confusion = confusion_of(&m, &x, &y)?;
    let mut r = SpotReport {
        data: data.display().to_string(),
        model: model.display().to_string(),
        captures: (samples.len(), failed),
        confusion,
        plain: None,
        label_noise: Vec::new(),
        salt_pepper: Vec::new(),
    };
    if let Some(td) = train_dir {
        let (xt, yt) = usable(&extract_dir_with(td, &nugget, None, progress)?);
        let params = m.params;
        let plain = FsvmParams { membership: Membership::None, ..params };
        r.plain = Some(confusion_of(&train_rows(&xt, &yt, &plain)?, &x, &y)?);
        r.label_noise = label_noise_curve((&xt, &yt), (&x, &y), &LABEL_NOISE, &params, seed)?;
        r.salt_pepper = salt_pepper_curve(td, data, &SALT_PEPPER, &nugget, &params, seed, progress)?;
    }
    if let Some(p) = report {
        data::write_atomic(p, r.html().as_bytes()).map_err(|source| TrainError::Write {
            what: "report",
            path: p.to_path_buf(),
            source,
        })?;
    }
    Ok(r)
}

/// The summary lines of a spot-weld evaluation (`evaluate spot`'s table).
pub fn summary(r: &SpotReport) -> String {
    let mut s = format!(
        "spot welds in {}: {} captures, {} without features, accuracy {:.2} %\n",
        r.data,
        r.captures.0,
        r.captures.1,
        100.0 * r.confusion.accuracy()
    );
    if let Some(p) = &r.plain {
        s.push_str(&format!("  plain SVM on the same data: {:.2} %\n", 100.0 * p.accuracy()));
    }
    for (name, pts) in [("label noise", &r.label_noise), ("salt-and-pepper", &r.salt_pepper)] {
        for p in pts.iter() {
            s.push_str(&format!(
                "  {name} {:>4.0} %: FSVM {:.2} %, plain SVM {:.2} %\n",
                100.0 * p.level,
                100.0 * p.fsvm,
                100.0 * p.svm
            ));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(n: usize, seed: u64) -> (Vec<Vec<f64>>, Vec<String>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let modes = modes();
        let mut x = Vec::new();
        let mut y = Vec::new();
        for i in 0..n {
            let k = i % modes.len();
            let row: Vec<f64> =
                (0..N_FEATURES).map(|d| if d == k { 3.0 } else { 0.0 } + rng.random::<f64>() - 0.5).collect();
            x.push(row);
            y.push(modes[k].clone());
        }
        (x, y)
    }

    #[test]
    fn a_manifest_label_outside_the_modes_is_an_error_naming_file_line_and_label()
    -> std::result::Result<(), Box<dyn std::error::Error>> {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        let dir = std::env::temp_dir().join(format!("weldsight-spot-labels-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        for name in ["a.png", "b.png"] {
            std::fs::write(dir.join(name), b"x")?;
        }
        std::fs::write(dir.join("manifest.csv"), "path,label,split\na.png,crack,train\nb.png,craked,test\n")?;
        let e = extract_dir(&dir, &NuggetParams::default(), None).err().map(|e| e.to_string()).unwrap_or_default();
        std::fs::remove_dir_all(&dir).ok();
        assert!(e.contains("manifest.csv") && e.contains("line 3") && e.contains("`craked`"), "{e}");
        Ok(())
    }

    #[test]
    fn separable_modes_are_learned_and_counted() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let (x, y) = rows(140, 1);
        let m = train_rows(&x, &y, &default_params())?;
        let (xt, yt) = rows(70, 2);
        let c = confusion_of(&m, &xt, &yt)?;
        assert_eq!(c.counts.iter().flatten().sum::<usize>(), 70);
        assert!(c.accuracy() > 0.98, "accuracy {}", c.accuracy());
        let pr = c.precision_recall();
        assert_eq!(pr.len(), 7);
        // Label noise flips about the asked share, never to the same label.
        let noisy = inject_label_noise(&y, 0.2, 3);
        let flipped = noisy.iter().zip(&y).filter(|(a, b)| a != b).count();
        assert!((15..=45).contains(&flipped), "{flipped}");
        Ok(())
    }

    #[test]
    fn salt_and_pepper_hits_the_share() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let mut img = GrayImage::new(100, 100, vec![1000; 10_000])?;
        salt_and_pepper(&mut img, 0.1, &mut ChaCha8Rng::seed_from_u64(4));
        let hit = img.data().iter().filter(|&&p| p != 1000).count();
        assert!((800..1200).contains(&hit), "{hit}");
        Ok(())
    }
}
