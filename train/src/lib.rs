//! weldsight's training and evaluation: accuracy of measurements against
//! ground truth (the figures `weldsight evaluate measure` prints), and the
//! spot-weld failure-mode ensemble ([`spot`], [`spot_report`]).

pub mod metrics;
pub mod spot;
pub mod spot_report;
