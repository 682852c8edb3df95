//! foundobj-models: the networks, on libtorch through tch.

pub mod attention;
pub mod backbone;
pub mod device;
pub mod policy;
