//! weldsight's training and evaluation. For now: accuracy of measurements
//! against ground truth (the figures `weldsight evaluate measure` prints);
//! the training loops of the learned models arrive with their issues.

pub mod metrics;
