//! Oriented bounding boxes, the separating axis test, exact box distances and the open-top truck model.
#![warn(missing_docs)]
