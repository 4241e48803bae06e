//! Narrow-butt seams on specular workpieces (Zeng et al. 2016,
//! papers/narrow-butt-specular-zeng2016.txt): the groove under the uniform
//! surface light source by minimum area-to-perimeter ratio ([`groove`]), and
//! the workpiece plane and the groove's 3-D point from the cross-line laser
//! ([`cross_laser`]).

pub mod cross_laser;
pub mod groove;

pub use cross_laser::{
    CrossLaser, CrossLaserParams, CrossLaserScratch, GrooveBand, SurfacePlane, fit_plane, groove_point,
    measure_cross_laser,
};
pub use groove::{Groove, GrooveMethod, GrooveParams, GrooveTracker, Region, Roi};
