//! Oriented bounding boxes, the separating axis test, exact box distances and the open-top
//! truck model.
//!
//! - [`Obb`]: an oriented box, from a pose and half extents, from an axis-aligned box, or from
//!   points by principal component analysis ([`Obb::from_points_pca`], as in the paper).
//! - [`sat_obb_obb`]: the separating axis test over all 15 candidate axes with the paper's
//!   signed result (positive: largest separation found, a lower bound of the clearance;
//!   negative: smallest overlap, the penetration depth, with its axis).
//! - [`exact`]: exact signed distances and closest points with parry (GJK / EPA).
//! - [`TriangulatedHull`]: exact point-to-convex-hull distances and projections, prepared once
//!   for many points (parry's `ConvexPolyhedron` queries, without their GJK iterations).
//! - [`truck`]: the truck as named boxes (open-top bed walls, floor, tail, cab, chassis) or as
//!   one naive solid box.
//!
//! Nothing here reads files; configuration structs derive `Deserialize`.
#![warn(missing_docs)]

pub mod exact;
mod hull;
mod obb;
mod sat;
pub mod truck;

pub use hull::TriangulatedHull;
pub use obb::{AabbConfig, Containment, Obb};
pub use sat::{
    EDGE_PARALLEL_TOLERANCE, SatAxis, SatFrame, SatResult, sat_obb_obb, sat_obb_obb_with_tolerance,
};

/// The float type of all geometry.
pub type Real = f64;

/// Everything that can go wrong in this crate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// A value is NaN or infinite.
    #[error("{what} is not finite")]
    NotFinite {
        /// Which value.
        what: &'static str,
    },
    /// Too few points to build a box.
    #[error("need at least {needed} points, got {got}")]
    TooFewPoints {
        /// Minimum.
        needed: usize,
        /// Given.
        got: usize,
    },
    /// A box with min above max, or a negative half extent.
    #[error("box {name:?} is empty or inverted: min {min:?}, max {max:?}")]
    BadBox {
        /// The part's name.
        name: String,
        /// Its minimum corner.
        min: [f64; 3],
        /// Its maximum corner.
        max: [f64; 3],
    },
    /// A truck or box configuration value out of range.
    #[error("invalid truck configuration: {0}")]
    Config(String),
    /// The exact query failed (degenerate shapes).
    #[error("exact distance query failed: {0}")]
    Query(String),
}
