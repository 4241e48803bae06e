//! The alignment CNN's evaluation report, drawn by [`infer::report::align`]
//! (re-exported here); this module only hands it the training record of
//! [`crate::align`] (`metrics.json`).

pub use infer::evaluate::metrics::Confusion;
pub use infer::report::align::{BAND_MM, BIN_MAX_MM, BIN_MM, EvalItem, GALLERY_MAX, band_accuracy, cnn_class, roc};
pub use infer::report::base64;

use crate::align::MetricsFile;

/// Renders the report ([`infer::report::align::render_report`]) with the
/// training curves of `metrics`.
pub fn render_report(title: &str, items: &[EvalItem], metrics: Option<&MetricsFile>, notes: &[String]) -> String {
    let m = metrics.map(|m| infer::report::align::MetricsFile {
        epochs: m
            .epochs
            .iter()
            .map(|e| infer::report::align::EpochMetrics {
                epoch: e.epoch,
                train_loss: e.train_loss,
                train_accuracy: e.train_accuracy,
                val_loss: e.val_loss,
                val_accuracy: e.val_accuracy,
                seconds: e.seconds,
            })
            .collect(),
        best_epoch: m.best_epoch,
        stopped_early: m.stopped_early,
        train_samples: m.train_samples,
        val_samples: m.val_samples,
    });
    infer::report::align::render_report(title, items, m.as_ref(), notes)
}
