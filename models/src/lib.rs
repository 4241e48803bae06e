//! weldsight's learned models: the alignment CNN (Burn, behind a feature) and
//! the fuzzy SVM ensemble arrive with their issues. The crate holds nothing
//! yet, so that the workspace layout of ARCHITECTURE.md is in place.
