//! PNG plots of the training curves (`plots/*.png`), drawn with plotters from the rows of
//! `metrics.csv`.
//!
//! Text needs a TrueType font: the first of `$FOUNDOBJ_PLOT_FONT` and a few common system
//! paths (DejaVu, Liberation, Noto) that exists is used. Without one the curves are drawn
//! without captions and axis labels, and a warning is logged once.

use std::path::Path;
use std::sync::OnceLock;

use foundobj_core::features::image_io::{ColorImage, write_color};
use plotters::prelude::*;

use crate::error::{Result, TrainingError};
use crate::metrics::MetricsRow;

/// The plots: file stem, title, and the columns drawn in it.
pub const PLOTS: [(&str, &str, &[&str]); 8] = [
    (
        "success",
        "trajectory success rate (against the banks; at the default threshold)",
        &["success_rate", "success_rate_at_default"],
    ),
    (
        "episode",
        "episode length and return",
        &["mean_episode_length", "mean_return"],
    ),
    (
        "losses",
        "losses",
        &["loss", "loss_surrogate", "loss_critic", "loss_aux"],
    ),
    (
        "entropy",
        "policy entropy",
        &["entropy_seed", "entropy_merge"],
    ),
    (
        "pseudo",
        "pseudo masks stored",
        &["pseudo_masks", "pseudo_semantic", "pseudo_new"],
    ),
    (
        "ap",
        "pseudo-mask AP (class-agnostic)",
        &[
            "pseudo_ap",
            "pseudo_ap50",
            "pseudo_ap25",
            "agent_ap",
            "agent_ap50",
        ],
    ),
    (
        "reward",
        "reward precision (IoU 0.5 per path, 0.25) and recall (IoU 0.5), against gt/",
        &[
            "reward_precision50",
            "reward_precision25",
            "reward_recall50",
            "precision50_geometric",
            "precision50_semantic",
            "precision50_both",
        ],
    ),
    (
        "throughput",
        "throughput",
        &["iter_per_s", "trajectories_per_s"],
    ),
];

const FONT_PATHS: [&str; 5] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/truetype/noto/NotoSans-Regular.ttf",
];

/// Registers a font once; whether text can be drawn.
fn font_available() -> bool {
    static FONT: OnceLock<bool> = OnceLock::new();
    *FONT.get_or_init(|| {
        let candidates = std::env::var("FOUNDOBJ_PLOT_FONT")
            .ok()
            .into_iter()
            .chain(FONT_PATHS.iter().map(|s| s.to_string()));
        for path in candidates {
            if let Ok(bytes) = std::fs::read(&path) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        tracing::warn!("no TrueType font found (set FOUNDOBJ_PLOT_FONT): plots have no text");
        false
    })
}

/// Writes every plot of [`PLOTS`] into `dir` (created if needed). Plots whose columns have
/// no value yet are skipped.
pub fn write_plots(dir: &Path, rows: &[MetricsRow]) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| TrainingError::io(dir, e))?;
    for (stem, title, columns) in PLOTS {
        let series: Vec<(&str, Vec<(f64, f64)>)> = columns
            .iter()
            .map(|c| {
                let points = rows
                    .iter()
                    .filter_map(|r| Some((r.get("iteration")?, r.get(c)?)))
                    .filter(|(_, y)| y.is_finite())
                    .collect();
                (*c, points)
            })
            .filter(|(_, p): &(&str, Vec<_>)| !p.is_empty())
            .collect();
        if series.is_empty() {
            continue;
        }
        let path = dir.join(format!("{stem}.png"));
        draw(&path, title, &series)
            .map_err(|e| TrainingError::Plot(format!("{}: cannot draw: {e}", path.display())))?;
    }
    Ok(())
}

fn draw(
    path: &Path,
    title: &str,
    series: &[(&str, Vec<(f64, f64)>)],
) -> std::result::Result<(), Box<dyn std::error::Error>> {
    write_png(path, (900, 500), |root| {
        root.fill(&WHITE)?;
        draw_lines(root, title, "iteration", series)
    })
}

/// Draws a `size` (width, height) figure with `draw` into memory and writes it to `path` as
/// a PNG (plotters draws; the one image encoder of the workspace, in `foundobj-core`, writes).
pub fn write_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(
        &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    ) -> std::result::Result<(), Box<dyn std::error::Error>>,
) -> std::result::Result<(), Box<dyn std::error::Error>> {
    let mut data = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut data, size).into_drawing_area();
        draw(&root)?;
        root.present()?;
    }
    let image = ColorImage {
        width: size.0,
        height: size.1,
        data,
    };
    write_color(path, &image)?;
    Ok(())
}

/// Draws `series` (name, points) as lines with a legend into `area`, titled `title`, the x
/// axis described as `x_desc`; the axes span the points. Without a font (see the module
/// documentation) the lines are drawn without text. Other figures (`foundobj bench quality`)
/// draw their panels with it.
pub fn draw_lines<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    x_desc: &str,
    series: &[(&str, Vec<(f64, f64)>)],
) -> std::result::Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    let text = font_available();
    let all = series.iter().flat_map(|(_, p)| p.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in all {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x1 < x0 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let pad = ((y1 - y0) * 0.05).max(1e-6);
    let (y0, y1) = (y0 - pad, y1 + pad);
    let mut builder = ChartBuilder::on(area);
    builder.margin(15);
    if text {
        builder
            .caption(title, ("sans-serif", 24))
            .x_label_area_size(40)
            .y_label_area_size(60);
    }
    let mut chart = builder.build_cartesian_2d(x0..x1, y0..y1)?;
    if text {
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .label_style(("sans-serif", 14))
            .draw()?;
    } else {
        chart
            .configure_mesh()
            .disable_x_mesh()
            .disable_y_mesh()
            .x_labels(0)
            .y_labels(0)
            .draw()?;
    }
    for (i, (name, points)) in series.iter().enumerate() {
        let colour = Palette99::pick(i).to_rgba();
        if points.len() < 30 {
            chart.draw_series(points.iter().map(|&p| Circle::new(p, 3, colour.filled())))?;
        }
        let drawn = chart.draw_series(LineSeries::new(
            points.iter().copied(),
            colour.stroke_width(2),
        ))?;
        if text {
            drawn
                .label(*name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
        }
    }
    if text && !series.is_empty() {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plots_are_png_files() {
        let dir = tempfile::tempdir().unwrap();
        let rows: Vec<MetricsRow> = (1..=5)
            .map(|i| {
                let mut r = MetricsRow::default();
                r.set("iteration", i as f64);
                r.set("success_rate", 0.1 * i as f64);
                r.set("loss", 1.0 / i as f64);
                r
            })
            .collect();
        write_plots(dir.path(), &rows).unwrap();
        let png = std::fs::read(dir.path().join("success.png")).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        assert!(dir.path().join("losses.png").is_file());
        assert!(!dir.path().join("ap.png").exists(), "no AP values yet");
    }
}
