//! Labelled datasets on disk (FORMATS.md §3), in either layout: ImageFolder
//! (`DIR/<split>/<label>/*`, or `DIR/<label>/*` with everything in `train`)
//! or a manifest `DIR/manifest.csv` with the columns `path,label,split` and any
//! extra columns. A split that is missing is drawn from `train`, per label,
//! with a caller-seeded ChaCha8 generator, so the same seed gives the same
//! split.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::capture::{Sidecar, images_in_dir, load_sidecar};
use crate::profile_csv::{csv_lines, split_record};
use crate::{DataError, Result};

/// File name of a dataset manifest inside the dataset directory.
pub const MANIFEST: &str = "manifest.csv";

/// Which part of a dataset a sample belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training samples.
    Train,
    /// Validation samples (early stopping, model selection).
    Val,
    /// Held-out test samples.
    Test,
}

impl Split {
    /// Every split, in directory order.
    pub const ALL: [Split; 3] = [Split::Train, Split::Val, Split::Test];

    /// The name used for directories and in manifests: `train`, `val`, `test`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }
}

named_values!(Split, "split");

/// One labelled capture of a dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// The image file (the dataset directory joined with the relative path).
    pub path: PathBuf,
    /// Class label.
    pub label: String,
    /// Which split it belongs to.
    pub split: Split,
    /// Extra manifest columns by header name; empty for ImageFolder datasets.
    pub extra: BTreeMap<String, String>,
    /// The manifest line (1-based) the sample was read from; `None` for
    /// ImageFolder datasets.
    pub line: Option<usize>,
}

impl Sample {
    /// The capture's sidecar, when it has one.
    pub fn sidecar(&self) -> Result<Option<Sidecar>> {
        load_sidecar(&self.path)
    }
}

/// A dataset: its directory and its samples, in layout order (ImageFolder:
/// split, label, file name; manifest: row order).
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// The dataset directory.
    pub root: PathBuf,
    /// Every sample.
    pub samples: Vec<Sample>,
}

/// How missing splits are drawn from `train`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplitParams {
    /// Seed of the ChaCha8 generator that draws the samples.
    pub seed: u64,
    /// Fraction of each label's training samples moved to `val` when the
    /// dataset has no `val` samples; in `[0, 1)`.
    pub val_fraction: f64,
    /// Fraction of each label's training samples moved to `test` when the
    /// dataset has no `test` samples; in `[0, 1)`.
    pub test_fraction: f64,
}

impl Default for SplitParams {
    /// Seed 0, 20 % validation, no test split.
    fn default() -> Self {
        Self { seed: 0, val_fraction: 0.2, test_fraction: 0.0 }
    }
}

impl SplitParams {
    /// Checks the fractions; `dir` names the dataset in errors.
    pub fn check(&self, dir: &Path) -> Result<()> {
        for (name, f) in [("val_fraction", self.val_fraction), ("test_fraction", self.test_fraction)] {
            if !(0.0..1.0).contains(&f) {
                return Err(DataError::dataset(
                    dir,
                    format!("split parameter `{name}`: expected a fraction in [0, 1), got {f}"),
                ));
            }
        }
        if self.val_fraction + self.test_fraction >= 1.0 {
            return Err(DataError::dataset(
                dir,
                format!(
                    "split parameters: val_fraction + test_fraction must be < 1, got {}",
                    self.val_fraction + self.test_fraction
                ),
            ));
        }
        Ok(())
    }
}

impl Dataset {
    /// Opens a dataset directory: `manifest.csv` if present, else the
    /// ImageFolder layout `DIR/<split>/<label>/*` or `DIR/<label>/*` (all
    /// `train`); then draws any missing `val`/`test` split from `train`.
    pub fn open(dir: &Path, split: &SplitParams) -> Result<Dataset> {
        split.check(dir)?;
        let meta = std::fs::metadata(dir).map_err(|e| DataError::io(dir, e))?;
        if !meta.is_dir() {
            return Err(DataError::dataset(dir, "expected a directory"));
        }
        let manifest = dir.join(MANIFEST);
        let mut samples = if manifest.is_file() { read_manifest(dir, &manifest)? } else { read_folders(dir)? };
        if samples.is_empty() {
            return Err(DataError::dataset(
                dir,
                format!(
                    "no samples; expected {MANIFEST}, DIR/<split>/<label>/<image> or \
                     DIR/<label>/<image>"
                ),
            ));
        }
        draw_missing_splits(&mut samples, split);
        Ok(Dataset { root: dir.to_path_buf(), samples })
    }

    /// The labels, sorted and unique.
    pub fn labels(&self) -> Vec<String> {
        let set: BTreeSet<&str> = self.samples.iter().map(|s| s.label.as_str()).collect();
        set.into_iter().map(str::to_string).collect()
    }

    /// Checks that every sample's label is one of `allowed` (a model's
    /// classes); the error names the manifest and its line, or the label's
    /// directory, the label found and the labels expected.
    pub fn check_labels(&self, allowed: &[&str]) -> Result<()> {
        let Some(bad) = self.samples.iter().find(|s| !allowed.contains(&s.label.as_str())) else {
            return Ok(());
        };
        let expected = format!("expected one of {}", allowed.join(", "));
        Err(match bad.line {
            Some(line) => DataError::dataset(
                &self.root.join(MANIFEST),
                format!("line {line}: label `{}` is not a class; {expected}", bad.label),
            ),
            None => DataError::dataset(
                &self.root,
                format!(
                    "label `{}` (directory of {}) is not a class; {expected}",
                    bad.label,
                    bad.path.strip_prefix(&self.root).unwrap_or(&bad.path).display()
                ),
            ),
        })
    }

    /// The samples of one split, in dataset order.
    pub fn split(&self, s: Split) -> impl Iterator<Item = &Sample> {
        self.samples.iter().filter(move |x| x.split == s)
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether the dataset has no samples (never true for an opened dataset).
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }
}

/// Sub-directories of `dir` that are not hidden, sorted by name.
fn subdirs(dir: &Path) -> Result<Vec<(String, PathBuf)>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| DataError::io(dir, e))? {
        let path = entry.map_err(|e| DataError::io(dir, e))?.path();
        let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else {
            continue;
        };
        if !name.starts_with('.') && path.is_dir() {
            out.push((name, path));
        }
    }
    out.sort();
    Ok(out)
}

/// Samples of `DIR/<label>/*` directories, all in `split`.
fn label_dirs(dir: &Path, split: Split, out: &mut Vec<Sample>) -> Result<()> {
    for (label, path) in subdirs(dir)? {
        for image in images_in_dir(&path)? {
            out.push(Sample { path: image, label: label.clone(), split, extra: BTreeMap::new(), line: None });
        }
    }
    Ok(())
}

fn read_folders(dir: &Path) -> Result<Vec<Sample>> {
    let dirs = subdirs(dir)?;
    let is_split = |name: &str| name.parse::<Split>().is_ok();
    let mut samples = Vec::new();
    if dirs.iter().any(|(name, _)| is_split(name)) {
        if let Some((other, _)) = dirs.iter().find(|(name, _)| !is_split(name)) {
            return Err(DataError::dataset(
                dir,
                format!(
                    "directory `{other}` beside split directories; expected either \
                     DIR/<split>/<label>/ with split in train, val, test, or DIR/<label>/"
                ),
            ));
        }
        for split in Split::ALL {
            let path = dir.join(split.as_str());
            if path.is_dir() {
                label_dirs(&path, split, &mut samples)?;
            }
        }
    } else {
        label_dirs(dir, Split::Train, &mut samples)?;
    }
    Ok(samples)
}

fn read_manifest(dir: &Path, manifest: &Path) -> Result<Vec<Sample>> {
    let text = std::fs::read_to_string(manifest).map_err(|e| DataError::io(manifest, e))?;
    let bad = |line: usize, problem: String| DataError::dataset(manifest, format!("line {line}: {problem}"));
    let mut lines = csv_lines(&text);
    let Some((header_line, header)) = lines.next() else {
        return Err(DataError::dataset(manifest, "empty manifest; expected the header path,label,split"));
    };
    let columns = split_record(header).map_err(|e| bad(header_line, e))?;
    let find = |name: &str| columns.iter().position(|c| c == name);
    let column = |name: &str| {
        find(name).ok_or_else(|| {
            bad(
                header_line,
                format!("header has no column `{name}`; expected path,label,split, found `{}`", columns.join(",")),
            )
        })
    };
    let (ipath, ilabel) = (column("path")?, column("label")?);
    let isplit = find("split");
    let mut samples = Vec::new();
    for (line, record) in lines {
        let cells = split_record(record).map_err(|e| bad(line, e))?;
        if cells.len() != columns.len() {
            return Err(bad(line, format!("expected {} fields like the header, found {}", columns.len(), cells.len())));
        }
        let cell = |i: usize| cells.get(i).map_or("", String::as_str);
        let rel = cell(ipath);
        if rel.is_empty() {
            return Err(bad(line, "empty `path`".into()));
        }
        let label = cell(ilabel);
        if label.is_empty() {
            return Err(bad(line, "empty `label`".into()));
        }
        let split = match isplit.map(cell) {
            None | Some("") => Split::Train,
            Some(s) => s.parse::<Split>().map_err(|e| bad(line, format!("column `split`: {e}")))?,
        };
        let path = dir.join(rel);
        if !path.is_file() {
            return Err(bad(line, format!("`{rel}` is not a file in {}", dir.display())));
        }
        let extra = columns
            .iter()
            .zip(&cells)
            .enumerate()
            .filter(|(i, _)| *i != ipath && *i != ilabel && Some(*i) != isplit)
            .map(|(_, (k, v))| (k.clone(), v.clone()))
            .collect();
        samples.push(Sample { path, label: label.to_string(), split, extra, line: Some(line) });
    }
    Ok(samples)
}

/// Moves a seeded random subset of each label's `train` samples to `val`
/// (when there is no `val` sample) and to `test` (when there is no `test`
/// sample), keeping at least one sample of each label in `train`.
fn draw_missing_splits(samples: &mut [Sample], params: &SplitParams) {
    let missing = |s: Split, f: f64| {
        if samples.iter().any(|x| x.split == s) { 0.0 } else { f }
    };
    let (vf, tf) = (missing(Split::Val, params.val_fraction), missing(Split::Test, params.test_fraction));
    if vf <= 0.0 && tf <= 0.0 {
        return;
    }
    let mut groups: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (i, s) in samples.iter().enumerate().filter(|(_, s)| s.split == Split::Train) {
        groups.entry(s.label.clone()).or_default().push(i);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    for mut idx in groups.into_values() {
        let n = idx.len();
        idx.shuffle(&mut rng);
        let mut n_val = (n as f64 * vf).round() as usize;
        let mut n_test = (n as f64 * tf).round() as usize;
        let keep = n.saturating_sub(1);
        while n_val + n_test > keep {
            if n_test >= n_val && n_test > 0 {
                n_test -= 1;
            } else {
                n_val = n_val.saturating_sub(1);
            }
        }
        let assign = idx
            .iter()
            .take(n_val)
            .map(|&i| (i, Split::Val))
            .chain(idx.iter().skip(n_val).take(n_test).map(|&i| (i, Split::Test)));
        for (i, split) in assign {
            if let Some(s) = samples.get_mut(i) {
                s.split = split;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    fn temp_dir(tag: &str) -> std::io::Result<PathBuf> {
        crate::test_util::temp_dir(&format!("dataset-{tag}"))
    }

    fn touch(path: &Path) -> std::io::Result<()> {
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)?;
        }
        std::fs::write(path, b"x")
    }

    fn err_of(dir: &Path, p: &SplitParams) -> String {
        Dataset::open(dir, p).err().map(|e| e.to_string()).unwrap_or_default()
    }

    #[test]
    fn dataset_reads_split_folders() -> TestResult {
        let dir = temp_dir("split")?;
        for (split, label, n) in [("train", "ok", 3), ("train", "bad", 2), ("val", "ok", 1), ("test", "bad", 1)] {
            for i in 0..n {
                touch(&dir.join(split).join(label).join(format!("{i}.png")))?;
            }
        }
        touch(&dir.join("train/ok/notes.txt"))?;
        touch(&dir.join("train/ok/0.json"))?;
        std::fs::create_dir_all(dir.join(".cache"))?;
        let ds = Dataset::open(&dir, &SplitParams::default())?;
        assert_eq!(ds.labels(), vec!["bad".to_string(), "ok".to_string()]);
        assert_eq!(ds.len(), 7);
        assert_eq!(ds.split(Split::Train).count(), 5, "present splits are not redrawn");
        assert_eq!(ds.split(Split::Val).count(), 1);
        assert_eq!(ds.split(Split::Test).count(), 1);
        let first = ds.samples.first().ok_or("no samples")?;
        assert_eq!(first.path, dir.join("train/bad/0.png"));
        assert_eq!((first.label.as_str(), first.split), ("bad", Split::Train));

        touch(&dir.join("stray/a.png"))?;
        let e = err_of(&dir, &SplitParams::default());
        assert!(e.contains("`stray`"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }

    #[test]
    fn dataset_seeded_split_is_deterministic_and_disjoint() -> TestResult {
        let dir = temp_dir("labels")?;
        for label in ["aligned", "misaligned"] {
            for i in 0..10 {
                touch(&dir.join(label).join(format!("{i:02}.png")))?;
            }
        }
        touch(&dir.join("single/0.png"))?;
        let p = SplitParams { seed: 7, val_fraction: 0.2, test_fraction: 0.1 };
        let a = Dataset::open(&dir, &p)?;
        let b = Dataset::open(&dir, &p)?;
        assert_eq!(a, b);
        assert_eq!(a.len(), 21);
        for label in ["aligned", "misaligned"] {
            let count = |s| a.split(s).filter(|x| x.label == label).count();
            assert_eq!((count(Split::Train), count(Split::Val), count(Split::Test)), (7, 2, 1));
        }
        let single: Vec<_> = a.samples.iter().filter(|s| s.label == "single").collect();
        assert!(single.len() == 1 && single.iter().all(|s| s.split == Split::Train));
        let paths = |s| a.split(s).map(|x| x.path.clone()).collect::<BTreeSet<_>>();
        let (train, val, test) = (paths(Split::Train), paths(Split::Val), paths(Split::Test));
        assert!(train.is_disjoint(&val) && train.is_disjoint(&test) && val.is_disjoint(&test));
        assert_eq!(train.len() + val.len() + test.len(), 21);

        let c = Dataset::open(&dir, &SplitParams { seed: 8, ..p })?;
        let val_c: BTreeSet<_> = c.split(Split::Val).map(|x| x.path.clone()).collect();
        assert_ne!(val, val_c, "another seed draws another split");

        let none = Dataset::open(&dir, &SplitParams { val_fraction: 0.0, ..p })?;
        assert_eq!(none.split(Split::Val).count(), 0);

        let e = err_of(&dir, &SplitParams { val_fraction: 1.5, ..p });
        assert!(e.contains("val_fraction"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }

    #[test]
    fn dataset_reads_manifest() -> TestResult {
        let dir = temp_dir("manifest")?;
        for name in ["img/a.png", "img/b.png", "img/c.png", "img/d.png"] {
            touch(&dir.join(name))?;
        }
        std::fs::write(dir.join("img/a.json"), r#"{"kind": "nugget", "truth": {"failure_mode": "crack"}}"#)?;
        std::fs::write(
            dir.join(MANIFEST),
            "path,operator,label,split\n\
             img/a.png,\"Smith, J\",crack,train\n\
             \n\
             img/b.png,Lee,normal,val\n\
             img/c.png,Lee,normal,test\n\
             img/d.png,,crack,\n",
        )?;
        let ds = Dataset::open(&dir, &SplitParams::default())?;
        assert_eq!(ds.labels(), vec!["crack".to_string(), "normal".to_string()]);
        let splits: Vec<Split> = ds.samples.iter().map(|s| s.split).collect();
        assert_eq!(splits, vec![Split::Train, Split::Val, Split::Test, Split::Train]);
        let a = ds.samples.first().ok_or("no samples")?;
        assert_eq!(a.path, dir.join("img/a.png"));
        assert_eq!(a.extra.get("operator").map(String::as_str), Some("Smith, J"));
        assert_eq!(a.extra.len(), 1);
        let side = a.sidecar()?.ok_or("no sidecar")?;
        assert_eq!(side.kind, crate::capture::Kind::Nugget);
        assert_eq!(ds.samples.get(1).map(|s| s.sidecar().ok().flatten()), Some(None));
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }

    #[test]
    fn dataset_manifest_errors_name_column_and_line() -> TestResult {
        let dir = temp_dir("manifest-bad")?;
        touch(&dir.join("a.png"))?;
        let p = SplitParams::default();
        let cases = [
            ("path,class,split\na.png,x,train\n", vec!["manifest.csv", "line 1", "`label`"]),
            ("path,label,split\na.png,x,train\na.png,x,training\n", vec!["line 3", "`training`"]),
            ("path,label,split\n\na.png,x\n", vec!["line 3", "3 fields"]),
            ("path,label,split\nmissing.png,x,train\n", vec!["line 2", "missing.png"]),
            ("path,label,split\na.png,,train\n", vec!["line 2", "`label`"]),
            ("path,label,split\n", vec!["no samples"]),
        ];
        for (text, needles) in cases {
            std::fs::write(dir.join(MANIFEST), text)?;
            let e = err_of(&dir, &p);
            assert!(e.starts_with("dataset "), "{e}");
            for n in needles {
                assert!(e.contains(n), "`{n}` not in: {e}");
            }
        }
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }

    #[test]
    fn dataset_labels_outside_the_classes_are_named_with_file_and_line() -> TestResult {
        let dir = temp_dir("classes")?;
        for name in ["a.png", "b.png"] {
            touch(&dir.join(name))?;
        }
        std::fs::write(
            dir.join(MANIFEST),
            "path,label,split
a.png,crack,train

b.png,bogus,train
",
        )?;
        let ds = Dataset::open(&dir, &SplitParams::default())?;
        assert_eq!(ds.samples.iter().map(|s| s.line).collect::<Vec<_>>(), vec![Some(2), Some(4)]);
        let modes = crate::sim::nugget::MODES;
        let e = ds.check_labels(&modes).err().map(|e| e.to_string()).unwrap_or_default();
        let want = format!("dataset {}: line 4: label `bogus` is not a class", dir.join(MANIFEST).display());
        assert!(e.starts_with(&want) && e.contains("normal, expulsion, blowhole"), "{e}");
        std::fs::write(
            dir.join(MANIFEST),
            "path,label,split
a.png,crack,train
b.png,normal,train
",
        )?;
        Dataset::open(&dir, &SplitParams::default())?.check_labels(&modes)?;

        let folders = temp_dir("classes-folders")?;
        touch(&folders.join("train/crack/0.png"))?;
        touch(&folders.join("train/weird/0.png"))?;
        let ds = Dataset::open(&folders, &SplitParams { val_fraction: 0.0, ..SplitParams::default() })?;
        let e = ds.check_labels(&modes).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("label `weird`") && e.contains("train/weird/0.png"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
        std::fs::remove_dir_all(&folders).ok();
        Ok(())
    }

    #[test]
    fn dataset_empty_or_missing_dir_errors() -> TestResult {
        let dir = temp_dir("empty")?;
        std::fs::create_dir_all(dir.join("label"))?;
        let e = err_of(&dir, &SplitParams::default());
        assert!(e.contains("no samples"), "{e}");
        assert!(matches!(Dataset::open(&dir.join("nope"), &SplitParams::default()), Err(DataError::Io { .. })));
        assert_eq!("val".parse::<Split>(), Ok(Split::Val));
        assert_eq!(serde_json::to_string(&Split::Test)?, "\"test\"");
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }
}
