//! foundobj-models: the networks, on libtorch through tch.

pub mod device;
