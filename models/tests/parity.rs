//! The fuzzy SVM against references: linfa-svm's decisions with every
//! membership 1, and scikit-learn's `SVC` with `sample_weight` (decision
//! values within 1e-3). The scikit-learn test needs `python3` with
//! scikit-learn; `bash .ci/run` installs it.

use std::path::PathBuf;
use std::process::Command;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use weldsight_models::fsvm::{BinaryFsvm, FsvmParams, Kernel, Membership};

type TestResult = Result<(), Box<dyn std::error::Error>>;

/// Two overlapping Gaussian blobs in `dim` dimensions, labels ±1.
fn blobs(n: usize, dim: usize, seed: u64) -> (Vec<Vec<f64>>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x = Vec::new();
    let mut y = Vec::new();
    for i in 0..n {
        let label = if i % 2 == 0 { 1.0 } else { -1.0 };
        let row: Vec<f64> = (0..dim)
            .map(|d| {
                let g: f64 = (0..6).map(|_| rng.random::<f64>()).sum::<f64>() - 3.0;
                g * 0.8 + if d < 2 { 0.9 * label } else { 0.0 }
            })
            .collect();
        x.push(row);
        y.push(label);
    }
    (x, y)
}

#[test]
fn plain_svm_makes_linfas_decisions() -> TestResult {
    use linfa::prelude::*;
    let (x, y) = blobs(300, 4, 7);
    let (xt, _) = blobs(200, 4, 8);
    let gamma = 0.25;
    let params = FsvmParams {
        c: 1.0,
        kernel: Kernel::Rbf { gamma },
        membership: Membership::None,
        eps: 1e-6,
        ..FsvmParams::for_dim(4)
    };
    let ours = BinaryFsvm::train(&x, &y, None, &params)?;
    let flat: Vec<f64> = x.iter().flatten().copied().collect();
    let arr = ndarray::Array2::from_shape_vec((x.len(), 4), flat)?;
    let targets = ndarray::Array1::from_iter(y.iter().map(|&v| v > 0.0));
    let ds = linfa::Dataset::new(arr, targets);
    let theirs = linfa_svm::Svm::<f64, bool>::params()
        .pos_neg_weights(1.0, 1.0)
        .gaussian_kernel(1.0 / gamma)
        .eps(1e-6)
        .fit(&ds)?;
    let flat_t: Vec<f64> = xt.iter().flatten().copied().collect();
    let arr_t = ndarray::Array2::from_shape_vec((xt.len(), 4), flat_t)?;
    let pred = theirs.predict(&arr_t);
    let mut disagree = 0;
    for (row, p) in xt.iter().zip(pred.iter()) {
        let d = ours.decision(row);
        // A point on the hyperplane itself may go either way.
        if (d > 0.0) != *p && d.abs() > 1e-3 {
            disagree += 1;
        }
    }
    assert_eq!(disagree, 0, "{disagree} of {} decisions differ from linfa-svm", xt.len());
    Ok(())
}

fn sklearn(dir: &std::path::Path, c: f64, gamma: f64, kernel: &str) -> Result<Vec<f64>, Box<dyn std::error::Error>> {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests").join("sklearn_svc.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(dir)
        .arg(c.to_string())
        .arg(gamma.to_string())
        .arg(kernel)
        .output()
        .map_err(|e| format!("cannot run python3 ({e}); install Python 3 and scikit-learn: `pip install scikit-learn` (bash .ci/run does this)"))?;
    if !out.status.success() {
        return Err(format!(
            "the scikit-learn reference failed; install it with `pip install scikit-learn` (bash .ci/run does this): {}",
            String::from_utf8_lossy(&out.stderr)
        )
        .into());
    }
    Ok(String::from_utf8(out.stdout)?.lines().map(str::parse).collect::<Result<_, _>>()?)
}

#[test]
fn fuzzy_svm_matches_sklearn_svc_with_sample_weight() -> TestResult {
    let (x, y) = blobs(240, 5, 11);
    let (xt, _) = blobs(120, 5, 12);
    let dir = std::env::temp_dir().join(format!("weldsight-fsvm-parity-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    for (kernel, name, c) in [
        (Kernel::Rbf { gamma: 0.2 }, "rbf", 3.0),
        (Kernel::Poly { gamma: 0.2, coef0: 1.0, degree: 3 }, "poly", 0.5),
        (Kernel::Linear, "linear", 0.7),
    ] {
        let params = FsvmParams {
            c,
            kernel,
            membership: Membership::LinWang { delta: 0.1 },
            eps: 1e-8,
            ..FsvmParams::for_dim(5)
        };
        let s = params.membership.memberships(&x, &y);
        assert!(s.iter().any(|&v| v < 0.5), "memberships should vary");
        let ours = BinaryFsvm::train(&x, &y, Some(&s), &params)?;
        let mut train = String::new();
        for ((row, yi), si) in x.iter().zip(&y).zip(&s) {
            let cols: Vec<String> = row.iter().map(|v| format!("{v:.17e}")).collect();
            train.push_str(&format!("{yi},{si:.17e},{}\n", cols.join(",")));
        }
        std::fs::write(dir.join("train.csv"), train)?;
        let test: String =
            xt.iter().map(|r| r.iter().map(|v| format!("{v:.17e}")).collect::<Vec<_>>().join(",") + "\n").collect();
        std::fs::write(dir.join("test.csv"), test)?;
        let gamma = match kernel {
            Kernel::Rbf { gamma } | Kernel::Poly { gamma, .. } => gamma,
            Kernel::Linear => 1.0,
        };
        let reference = sklearn(&dir, c, gamma, name)?;
        assert_eq!(reference.len(), xt.len());
        let worst = xt.iter().zip(&reference).map(|(r, d)| (ours.decision(r) - d).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-3, "{name}: largest decision difference {worst}");
    }
    std::fs::remove_dir_all(&dir)?;
    Ok(())
}
