//! Denavit-Hartenberg chains and the LHD working device: inclinations to joint angles, tooth tip and bucket key points.
#![warn(missing_docs)]
