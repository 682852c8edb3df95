//! `foundobj dbscan`: DBSCAN with scikit-learn's semantics on a point file, for inspection.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use foundobj_core::dbscan::dbscan;
use foundobj_core::npy::read_f32;
use foundobj_core::ply::read_ply;

/// Arguments of `foundobj dbscan`.
#[derive(clap::Args, Debug)]
#[command(
    about = "DBSCAN (scikit-learn semantics) of a point file, for inspection",
    long_about = "DBSCAN with scikit-learn's semantics exactly (neighbourhood: distance ≤ eps, \
                  the point itself included; core: at least --min-samples neighbours; clusters \
                  numbered by their lowest-index core point). Points come from a PLY file (its \
                  vertices), a .npy array of shape [N, 3] (float arrays are read as f32), or a \
                  text file with one `x y z` line per point. Writes one label per line (-1 = \
                  noise) and, with --core-out, one 0/1 core flag per line."
)]
pub struct Args {
    /// Point file: .ply, .npy ([N, 3]) or .txt (`x y z` per line).
    #[arg(long, value_name = "FILE")]
    pub points: PathBuf,
    /// Neighbourhood radius.
    #[arg(long, value_name = "E")]
    pub eps: f64,
    /// Neighbours (the point included) that make a point core.
    #[arg(long, value_name = "M")]
    pub min_samples: usize,
    /// Output: one cluster label per point and line, -1 for noise.
    #[arg(long, value_name = "labels.txt")]
    pub out: PathBuf,
    /// Optional output: one core flag (1 or 0) per point and line.
    #[arg(long, value_name = "core.txt")]
    pub core_out: Option<PathBuf>,
}

/// Reads the points of a .ply, .npy or .txt file.
fn read_points(path: &Path) -> anyhow::Result<Vec<[f64; 3]>> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("ply") => Ok(read_ply(path)?
            .vertices
            .iter()
            .map(|p| p.map(f64::from))
            .collect()),
        Some("npy") => {
            let a = read_f32(path)?;
            if a.shape.len() != 2 || a.shape[1] != 3 {
                bail!(
                    "{}: expected an array of shape [N, 3], got {:?}",
                    path.display(),
                    a.shape
                );
            }
            Ok(a.data
                .chunks_exact(3)
                .map(|c| [c[0], c[1], c[2]].map(f64::from))
                .collect())
        }
        Some("txt") => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            let mut points = Vec::new();
            for (i, line) in text.lines().enumerate() {
                if line.trim().is_empty() {
                    continue;
                }
                let v: Vec<f64> = line
                    .split_whitespace()
                    .map(str::parse)
                    .collect::<Result<_, _>>()
                    .with_context(|| format!("{}:{}: not a number", path.display(), i + 1))?;
                let [x, y, z] = v[..] else {
                    bail!(
                        "{}:{}: expected 3 coordinates, got {}",
                        path.display(),
                        i + 1,
                        v.len()
                    );
                };
                points.push([x, y, z]);
            }
            Ok(points)
        }
        _ => bail!(
            "{}: unknown point file type (expected .ply, .npy or .txt)",
            path.display()
        ),
    }
}

/// Writes one value per line.
fn write_lines<T: std::fmt::Display>(
    path: &Path,
    values: impl Iterator<Item = T>,
) -> anyhow::Result<()> {
    let mut text = String::new();
    for v in values {
        writeln!(text, "{v}").expect("writing to a String cannot fail");
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let points = read_points(&args.points)?;
    let start = Instant::now();
    let result = dbscan(&points, args.eps, args.min_samples)
        .with_context(|| format!("DBSCAN of {}", args.points.display()))?;
    let elapsed = start.elapsed();
    write_lines(&args.out, result.labels.iter())?;
    if let Some(core_out) = &args.core_out {
        write_lines(core_out, result.core.iter().map(|&c| u8::from(c)))?;
    }
    eprintln!(
        "{} points: {} clusters, {} noise, {} core ({:.2} ms)",
        points.len(),
        result.num_clusters,
        result.num_noise(),
        result.core.iter().filter(|&&c| c).count(),
        elapsed.as_secs_f64() * 1e3
    );
    Ok(())
}
