//! Evaluation against truth: the pipelines run on captures that carry truth
//! in their sidecars (simulated or labelled), and their results compared
//! with it. Every kind with a geometric truth is here: beads, butt joints
//! and profiles ([`measure`]), narrow-butt streams ([`narrow_butt`]) and
//! multi-pass streams ([`multipass`]); [`metrics`] has the statistics.
//! (The learned models' evaluations, which need their training sets, are in
//! `train`.)

pub mod measure;
pub mod metrics;
pub mod multipass;
pub mod narrow_butt;
