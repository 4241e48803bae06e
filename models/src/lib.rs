//! weldsight's learned models: the fuzzy SVM and the spot-weld failure-mode
//! ensemble ([`fsvm`]); the alignment CNN arrives with its issue.

pub mod fsvm;
