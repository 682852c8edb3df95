//! Semantic features from images (REFERENCE §1.4): the geometry of projecting a scene's points
//! into posed RGB-D frames. The 2-D feature extractor itself runs on libtorch and lives in
//! `foundobj-models` (`extractor`, `feature_projection`); everything here is plain Rust.
//!
//! - [`image_io`]: colour JPEG/PNG and 16-bit depth PNG frames.
//! - [`camera`]: pinhole intrinsics (with OpenScene's rescaling rule) and 4×4 pose files.
//! - [`frames`]: the frames of a scene in ScanNet's SensReader layout or OpenScene's
//!   `scannet_2d` layout.
//! - [`projection`]: point → pixel with the depth test, and the bicubic taps that sample a
//!   coarse feature map at a pixel exactly as PyTorch's bicubic upsampling would.
//! - [`record`]: the per-scene record of a projection (`DATASET/features/<scene>.json`), which
//!   flags the superpoints no frame observed and makes the command resumable.

pub mod camera;
pub mod frames;
pub mod image_io;
pub mod projection;
pub mod record;
pub mod render;

pub use camera::{Intrinsics, Pose};

/// ImageNet's channel means (what DINOv2 was trained with): the default normalisation of
/// an extractor's input.
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
/// ImageNet's channel standard deviations.
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];
pub use frames::{FrameFiles, FramesLayout, SceneFrames};
pub use image_io::{ColorImage, DepthImage};
pub use projection::{FrameView, Hit, ProjectionConfig};
pub use record::ProjectionRecord;
