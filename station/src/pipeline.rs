//! A source's pipeline, one per worker and source (its buffers reused frame
//! to frame): the stripe measurement of bead and butt-joint sources (with
//! their acceptance limits and seam axis), the alignment CNN of a butt-joint
//! source with `method = "cnn"`, the spot-weld model; each run gives the §4
//! JSON, the stored verdict and the frame's verdict for its part. Stream
//! sources have no per-worker pipeline ([`crate::streams`]).

use std::path::Path;
use std::time::Instant;

use data::align::AlignPreprocessor;
use data::capture::Sidecar;
use features::butt_joint::JointLabel;
use infer::align::{AlignResult, AlignSession};
use infer::measure::{StripeResult, StripeStation, StripeTask};
use infer::record::Record;
use infer::spot::{NuggetResult, SpotStation};
use serde_json::Value;

use crate::config::{JointMethod, SourceConfig, SourceKind};
use crate::parts::FrameVerdict;
use crate::{Result, StationError};

/// A source's pipeline, one per worker (its buffers are reused frame to frame).
pub(crate) enum Pipeline {
    Stripe(Box<StripeStation>),
    Spot(Box<SpotStation>),
    Cnn(Box<CnnJoint>),
}

/// A butt-joint source's alignment CNN: the exported model in an ONNX
/// Runtime session (one intra-op thread: the workers are the parallelism),
/// the model's preprocessing with the source's calibration, and the input
/// and output buffers reused frame to frame.
pub(crate) struct CnnJoint {
    session: AlignSession,
    pre: AlignPreprocessor,
    input: Vec<f32>,
    probs: Vec<f32>,
}

impl CnnJoint {
    fn open(s: &SourceConfig, ort_lib: Option<&Path>) -> std::result::Result<Self, String> {
        let model = s.model.as_deref().ok_or("no model")?;
        let lib = infer::align::find_ort_library(ort_lib).map_err(|e| e.to_string())?;
        let session = AlignSession::open(model, &lib, 1).map_err(|e| e.to_string())?;
        let params = session.input_params().map_err(|e| e.to_string())?;
        let pre = AlignPreprocessor::new(params, s.calibration.as_deref()).map_err(|e| e.to_string())?;
        let input = vec![0.0; session.input_len()];
        Ok(Self { session, pre, input, probs: Vec::with_capacity(1) })
    }

    /// The CNN's decision on one decoded capture, as `infer align` gives it.
    fn classify(&mut self, name: &str, image: &features::image::GrayImage) -> std::result::Result<AlignResult, String> {
        let t = Instant::now();
        self.pre.from_image(image, Path::new(name), &mut self.input).map_err(|e| e.to_string())?;
        self.session.normalise(&mut self.input);
        self.session.run(&self.input, &mut self.probs).map_err(|e| e.to_string())?;
        let p = self.probs.first().copied().map(f64::from).ok_or("the model gave no probability")?;
        AlignResult::from_probability(p, t.elapsed().as_micros() as u64)
    }
}

impl Pipeline {
    pub(crate) fn new(s: &SourceConfig, ort_lib: Option<&Path>) -> Result<Self> {
        let fail = |message: String| StationError::Pipeline { source_name: s.name.clone(), message };
        match s.kind {
            SourceKind::ButtJoint if s.method == Some(JointMethod::Cnn) => {
                Ok(Self::Cnn(Box::new(CnnJoint::open(s, ort_lib).map_err(fail)?)))
            }
            SourceKind::Bead | SourceKind::ButtJoint => Self::stripe(s),
            SourceKind::NarrowButt | SourceKind::Multipass => {
                Err(fail("a stream source's frames are measured by its stream (station::streams)".into()))
            }
            SourceKind::Spot => {
                let path = s.model.as_deref().ok_or_else(|| fail("no model".into()))?;
                let model = infer::spot::load_model(path).map_err(|e| fail(e.to_string()))?;
                let station = SpotStation::new(model, features::nugget::NuggetParams::default())
                    .map_err(|e| fail(e.to_string()))?;
                Ok(Self::Spot(Box::new(station)))
            }
        }
    }

    /// A bead or butt-joint source's stripe measurement (also what draws a
    /// CNN source's overlay).
    pub(crate) fn stripe(s: &SourceConfig) -> Result<Self> {
        let task = match s.kind {
            SourceKind::Bead => {
                StripeTask::Bead(features::bead::BeadParams::default(), s.limits.clone().unwrap_or_default().limits())
            }
            _ => StripeTask::Joint(features::butt_joint::JointParams::default()),
        };
        // The calibration is the source's, whatever the sidecar names.
        let mut station = StripeStation::new(task, s.calibration.as_deref()).with_seam_axis(s.seam_axis);
        station
            .check_calibration()
            .map_err(|e| StationError::Pipeline { source_name: s.name.clone(), message: e.to_string() })?;
        Ok(Self::Stripe(Box::new(station)))
    }

    /// Runs one decoded capture; the §4 JSON, the stored verdict and the part's frame verdict.
    pub(crate) fn run(
        &mut self,
        name: &str,
        sidecar: &Sidecar,
        image: &features::image::GrayImage,
    ) -> (Value, Option<String>, FrameVerdict) {
        match self {
            Self::Stripe(station) => {
                let rec: Record<StripeResult> = station.measure_image(name, image, Some(sidecar));
                let (verdict, frame) = match rec.value() {
                    Some(StripeResult::Bead(b)) => {
                        let v = b.verdict;
                        let name = serde_json::to_value(v).ok().and_then(|v| v.as_str().map(str::to_string));
                        let frame = match v {
                            features::bead::Verdict::Accept => FrameVerdict::Accept,
                            features::bead::Verdict::Warn => FrameVerdict::Warn,
                            features::bead::Verdict::Reject => FrameVerdict::Reject,
                        };
                        (name, frame)
                    }
                    Some(StripeResult::Joint(j)) => {
                        let name = serde_json::to_value(j.label).ok().and_then(|v| v.as_str().map(str::to_string));
                        let frame = match (j.label, j.second_look) {
                            (JointLabel::Misaligned, _) => FrameVerdict::Reject,
                            (_, true) => FrameVerdict::Warn,
                            _ => FrameVerdict::Accept,
                        };
                        (name, frame)
                    }
                    None => (None, FrameVerdict::Failed),
                };
                (rec.to_json(), verdict, frame)
            }
            Self::Spot(station) => {
                let t = Instant::now();
                let outcome = station
                    .classify_image(image)
                    .map(|(m, p)| NuggetResult::new(&m, &p, t.elapsed().as_micros() as u64));
                let rec = Record::new(name, outcome);
                let mode = rec.to_json().get("failure_mode").and_then(Value::as_str).map(str::to_string);
                let frame = match mode.as_deref() {
                    None => FrameVerdict::Failed,
                    Some("normal") => FrameVerdict::Accept,
                    Some(_) => FrameVerdict::Reject,
                };
                (rec.to_json(), mode, frame)
            }
            Self::Cnn(cnn) => {
                let rec = Record::new(name, cnn.classify(name, image));
                let (label, frame) = match rec.value() {
                    Some(a) => (
                        serde_json::to_value(a.class).ok().and_then(|v| v.as_str().map(str::to_string)),
                        if a.class == JointLabel::Misaligned { FrameVerdict::Reject } else { FrameVerdict::Accept },
                    ),
                    None => (None, FrameVerdict::Failed),
                };
                (rec.to_json(), label, frame)
            }
        }
    }
}
