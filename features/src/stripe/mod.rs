//! Laser-stripe extraction: the LPG paper's one-pixel line (Bradley–Roth,
//! largest object, one pixel per column) and weldsight's sub-pixel ridge
//! centre used for measuring.

pub mod centre;
pub mod one_pixel;

pub use centre::{RidgeParams, Stripe, StripeScratch, extract_stripe};
