//! Evaluation against truth: the pipelines run on captures that carry truth
//! in their sidecars (simulated or labelled), and their results compared
//! with it. Every kind with a geometric truth is here: beads, butt joints
//! and profiles ([`measure`]), narrow-butt streams ([`narrow_butt`]) and
//! multi-pass streams ([`multipass`]), and the exported alignment CNN
//! beside the geometric joint measurement ([`align`]); [`metrics`] has the
//! statistics. (The spot-weld comparisons that retrain on noisy data need
//! the training set and live in `train`.)

pub mod align;
pub mod measure;
pub mod metrics;
pub mod multipass;
pub mod narrow_butt;
