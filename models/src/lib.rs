//! foundobj-models: the networks, on libtorch through tch.

pub mod attention;
pub mod backbone;
pub mod center_field;
pub mod device;
pub mod extractor;
pub mod feature_projection;
pub mod optim;
pub mod policy;
pub mod weights;
