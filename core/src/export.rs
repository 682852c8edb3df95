//! Exporters: ScanNet benchmark prediction files and coloured PLY files for viewing.
//!
//! Prediction files: `PRED_DIR/<scene>.txt` with one line `pred_mask/<scene>_<i>.txt <label>
//! <score>` per mask, and `PRED_DIR/pred_mask/<scene>_<i>.txt` with one 0/1 per vertex, in the
//! scene's (the original mesh's) vertex order. Scores are written with round-trip precision so
//! that re-reading them gives the same ranking.

use std::io::Write;
use std::path::Path;

use crate::eval::ScenePred;
use crate::mesh::Mesh;
use crate::ply::{PlyEncoding, write_ply};
use crate::{Error, Result};

/// Writes the prediction files of `scene` (with `num_vertices` vertices) into `pred_dir`.
pub fn write_prediction_files(
    pred_dir: &Path,
    scene: &str,
    num_vertices: usize,
    pred: &ScenePred,
) -> Result<()> {
    let mask_dir = pred_dir.join("pred_mask");
    std::fs::create_dir_all(&mask_dir).map_err(|e| Error::io(&mask_dir, e))?;
    let mut index = String::new();
    let mut bytes = vec![b'0'; 2 * num_vertices];
    for (i, inst) in pred.instances.iter().enumerate() {
        if let Some(&v) = inst.vertices.iter().find(|&&v| v as usize >= num_vertices) {
            return Err(Error::invalid(format!(
                "scene {scene}: mask {i} has vertex {v}, beyond the {num_vertices} vertices"
            )));
        }
        for (k, b) in bytes.iter_mut().enumerate() {
            *b = if k % 2 == 1 { b'\n' } else { b'0' };
        }
        for &v in &inst.vertices {
            bytes[2 * v as usize] = b'1';
        }
        let rel = format!("pred_mask/{scene}_{i:03}.txt");
        let path = pred_dir.join(&rel);
        std::fs::write(&path, &bytes).map_err(|e| Error::io(&path, e))?;
        index.push_str(&format!("{rel} {} {}\n", inst.label, inst.score));
    }
    let path = pred_dir.join(format!("{scene}.txt"));
    let mut file = std::fs::File::create(&path).map_err(|e| Error::io(&path, e))?;
    file.write_all(index.as_bytes())
        .map_err(|e| Error::io(&path, e))
}

/// Writes `mesh` with every vertex coloured by its mask (later masks paint over earlier
/// ones; vertices in no mask are grey), as binary PLY for MeshLab, CloudCompare or Open3D.
pub fn write_coloured_ply(path: &Path, mesh: &Mesh, pred: &ScenePred) -> Result<()> {
    let mut colours = vec![[90u8, 90, 90]; mesh.len()];
    for (i, inst) in pred.instances.iter().enumerate() {
        let c = crate::colour::instance_colour(i as u64);
        for &v in &inst.vertices {
            let slot = colours.get_mut(v as usize).ok_or_else(|| {
                Error::invalid(format!(
                    "mask {i} has vertex {v}, beyond the {} vertices",
                    mesh.len()
                ))
            })?;
            *slot = c;
        }
    }
    let out = Mesh {
        colors: Some(colours),
        alpha: None,
        ..mesh.clone()
    };
    write_ply(path, &out, PlyEncoding::BinaryLittleEndian)
}
