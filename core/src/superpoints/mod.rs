//! Superpoints.
