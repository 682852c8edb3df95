//! The report's figures: PR curves at IoU 0.5 (one line per row, train and held-out panels)
//! and training curves (success rate, return, pseudo AP50; one line per run), drawn with the
//! learner's line charts ([`foundobj_training::plots::draw_lines`]).

use std::path::Path;

use anyhow::anyhow;
use foundobj_core::eval::PrPoint;
use foundobj_training::plots::{draw_lines, write_png};
use plotters::prelude::*;

/// A named line.
pub type Line = (String, Vec<(f64, f64)>);

/// The PR curve as (recall, precision) points in descending-score order, closed at recall 0
/// with precision 1 as the AP integral closes it.
pub fn pr_line(points: &[PrPoint]) -> Vec<(f64, f64)> {
    if points.is_empty() {
        return Vec::new();
    }
    let mut line: Vec<(f64, f64)> = points.iter().map(|p| (p.recall, p.precision)).collect();
    line.push((0.0, 1.0));
    line
}

/// Writes a figure of `panels` (title, x axis, lines) stacked vertically, each `height`
/// pixels high.
pub fn write_panels(
    path: &Path,
    height: u32,
    panels: &[(&str, &str, Vec<Line>)],
) -> anyhow::Result<()> {
    let draw = || -> Result<(), Box<dyn std::error::Error>> {
        write_png(path, (1000, height * panels.len() as u32), |root| {
            root.fill(&WHITE)?;
            let areas = root.split_evenly((panels.len(), 1));
            for (area, (title, x_desc, lines)) in areas.iter().zip(panels) {
                let series: Vec<(&str, Vec<(f64, f64)>)> = lines
                    .iter()
                    .filter(|(_, p)| !p.is_empty())
                    .map(|(n, p)| (n.as_str(), p.clone()))
                    .collect();
                draw_lines(area, title, x_desc, &series)?;
            }
            Ok(())
        })
    };
    draw().map_err(|e| anyhow!("{}: cannot draw: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pr_line_closes_at_recall_zero() {
        let points = [
            PrPoint {
                score: 0.2,
                precision: 0.5,
                recall: 1.0,
            },
            PrPoint {
                score: 0.9,
                precision: 1.0,
                recall: 0.5,
            },
        ];
        assert_eq!(pr_line(&points), vec![(1.0, 0.5), (0.5, 1.0), (0.0, 1.0)]);
        assert!(pr_line(&[]).is_empty());
    }
}
