//! Pinhole intrinsics and camera poses, and their text files (ScanNet's SensReader and
//! OpenScene write 4×4 matrices as whitespace-separated rows).

use std::path::Path;

use nalgebra::Matrix4;

use crate::{Error, Result};

/// Pinhole intrinsics in pixels: `u = fx·x/z + cx`, `v = fy·y/z + cy`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal length along image columns.
    pub fx: f64,
    /// Focal length along image rows.
    pub fy: f64,
    /// Principal point column.
    pub cx: f64,
    /// Principal point row.
    pub cy: f64,
}

impl Intrinsics {
    /// ScanNet's depth camera for 640×480 frames (REFERENCE §1.4): fx = fy = 577.870605,
    /// cx = 319.5, cy = 239.5. What FoundObj uses for every scene.
    pub const SCANNET_DEPTH_640X480: Intrinsics = Intrinsics {
        fx: 577.870605,
        fy: 577.870605,
        cx: 319.5,
        cy: 239.5,
    };

    /// The intrinsics of the same camera for images resized from `from` to `to` (both
    /// `(width, height)`), by OpenScene's `adjust_intrinsic` rule (which made the
    /// `scannet_2d/intrinsics.txt` FoundObj used): focal lengths scale with the resized width
    /// `floor(to.h · from.w / from.h)` and the height, the principal point by
    /// `(to − 1) / (from − 1)`.
    pub fn rescaled(&self, from: (u32, u32), to: (u32, u32)) -> Intrinsics {
        if from == to {
            return *self;
        }
        let resize_width = (to.1 as f64 * from.0 as f64 / from.1 as f64).floor();
        Intrinsics {
            fx: self.fx * resize_width / from.0 as f64,
            fy: self.fy * to.1 as f64 / from.1 as f64,
            cx: self.cx * (to.0 as f64 - 1.0) / (from.0 as f64 - 1.0),
            cy: self.cy * (to.1 as f64 - 1.0) / (from.1 as f64 - 1.0),
        }
    }

    /// Reads a 3×3 or 4×4 intrinsic matrix file (`fx 0 cx / 0 fy cy / 0 0 1 …`).
    pub fn read(path: &Path) -> Result<Intrinsics> {
        let values = read_numbers(path)?;
        let (fx, cx, fy, cy) = match values.len() {
            9 => (values[0], values[2], values[4], values[5]),
            16 => (values[0], values[2], values[5], values[6]),
            n => {
                return Err(Error::format(
                    path,
                    format!("{n} numbers, expected a 3×3 or 4×4 intrinsic matrix"),
                ));
            }
        };
        let k = Intrinsics { fx, fy, cx, cy };
        if !(fx > 0.0 && fy > 0.0 && [fx, fy, cx, cy].iter().all(|v| v.is_finite())) {
            return Err(Error::format(
                path,
                format!("intrinsics {k:?}: focal lengths must be positive and finite"),
            ));
        }
        Ok(k)
    }
}

/// A camera-to-world pose (4×4, metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose(pub Matrix4<f64>);

impl Pose {
    /// Reads a 4×4 camera-to-world pose file. `Ok(None)` for a pose with a non-finite entry:
    /// ScanNet marks frames whose tracking failed with `-inf` poses, and those frames are
    /// skipped, not errors.
    pub fn read(path: &Path) -> Result<Option<Pose>> {
        let values = read_numbers(path)?;
        if values.len() != 16 {
            return Err(Error::format(
                path,
                format!("{} numbers, expected a 4×4 pose", values.len()),
            ));
        }
        if values.iter().any(|v| !v.is_finite()) {
            return Ok(None);
        }
        Ok(Some(Pose(Matrix4::from_row_slice(&values))))
    }

    /// The world-to-camera transform (the inverse pose), `None` when the matrix is singular.
    pub fn world_to_camera(&self) -> Option<Matrix4<f64>> {
        self.0.try_inverse()
    }
}

/// Every number of a whitespace-separated text file (`inf`, `-inf` and `nan` included).
fn read_numbers(path: &Path) -> Result<Vec<f64>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    text.split_whitespace()
        .map(|t| {
            t.parse::<f64>()
                .map_err(|_| Error::format(path, format!("{t:?} is not a number")))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn openscene_rescaling_gives_its_320x240_intrinsics() {
        let k = Intrinsics::SCANNET_DEPTH_640X480.rescaled((640, 480), (320, 240));
        assert!((k.fx - 288.9353025).abs() < 1e-9);
        assert!((k.fy - 288.9353025).abs() < 1e-9);
        assert!((k.cx - 159.5).abs() < 1e-12);
        assert!((k.cy - 119.5).abs() < 1e-12);
    }

    #[test]
    fn reads_matrices_and_flags_invalid_poses() {
        let dir = tempfile::tempdir().unwrap();
        let k = dir.path().join("k.txt");
        std::fs::write(&k, "500 0 100 0\n0 400 80 0\n0 0 1 0\n0 0 0 1\n").unwrap();
        let k = Intrinsics::read(&k).unwrap();
        assert_eq!((k.fx, k.fy, k.cx, k.cy), (500.0, 400.0, 100.0, 80.0));
        let p = dir.path().join("p.txt");
        std::fs::write(&p, "-inf -inf -inf -inf\n".repeat(4)).unwrap();
        assert_eq!(Pose::read(&p).unwrap(), None);
        std::fs::write(&p, "1 0 0 1\n0 1 0 2\n0 0 1 3\n0 0 0 1\n").unwrap();
        let w2c = Pose::read(&p).unwrap().unwrap().world_to_camera().unwrap();
        assert_eq!(w2c[(0, 3)], -1.0);
        std::fs::write(&p, "1 0 0\n").unwrap();
        assert!(Pose::read(&p).unwrap_err().to_string().contains("4×4"));
    }
}
