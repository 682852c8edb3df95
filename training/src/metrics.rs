//! `metrics.csv`: one row per training iteration under a fixed header.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Result, TrainingError};

/// The columns of `metrics.csv`, in order: the first ones, then the time split's newer
/// columns ([`foundobj_process::metrics::PHASE_COLUMNS`]). Columns are only ever added at the
/// end, so an earlier version's file has a prefix of them.
pub const COLUMNS: [&str; 68] = concat(FIRST_COLUMNS, foundobj_process::metrics::PHASE_COLUMNS);

/// `a` then `b` (`N` = both lengths, checked when the constant is evaluated).
const fn concat<const A: usize, const B: usize, const N: usize>(
    a: [&'static str; A],
    b: [&'static str; B],
) -> [&'static str; N] {
    assert!(A + B == N, "metrics: the column count");
    let mut out = [""; N];
    let mut i = 0;
    while i < A {
        out[i] = a[i];
        i += 1;
    }
    let mut j = 0;
    while j < B {
        out[A + j] = b[j];
        j += 1;
    }
    out
}

/// The columns before the time split's newer ones.
const FIRST_COLUMNS: [&str; 51] = [
    "iteration",
    "elapsed_s",
    "scenes",
    "tasks",
    "trajectories",
    "kept_trajectories",
    "skipped_anchors",
    "success_rate",
    "success_rate_at_default",
    "mean_episode_length",
    "mean_return",
    "mean_step_reward",
    "candidates_scored",
    "loss",
    "loss_surrogate",
    "loss_critic",
    "loss_aux",
    "entropy_seed",
    "entropy_merge",
    "clip_fraction",
    "approx_kl",
    "pseudo_new",
    "pseudo_masks",
    "pseudo_semantic",
    "rollout_s",
    "update_s",
    "iter_per_s",
    "trajectories_per_s",
    "candidates_per_s",
    "pseudo_ap",
    "pseudo_ap50",
    "pseudo_ap25",
    "agent_ap",
    "agent_ap50",
    "agent_ap25",
    "reward_precision50",
    "reward_precision25",
    "reward_recall50",
    "accepted_geometric",
    "precision50_geometric",
    "accepted_semantic",
    "precision50_semantic",
    "accepted_both",
    "precision50_both",
    "lag_min",
    "lag_mean",
    "lag_max",
    "tasks_reissued",
    "submissions_duplicate",
    "submissions_rejected",
    "actors",
];

/// One row: a value (or nothing) per column of [`COLUMNS`].
#[derive(Debug, Clone, PartialEq)]
pub struct MetricsRow(pub [Option<f64>; COLUMNS.len()]);

impl Default for MetricsRow {
    fn default() -> Self {
        MetricsRow([None; COLUMNS.len()])
    }
}

impl MetricsRow {
    /// Sets column `name` (which must be one of [`COLUMNS`]).
    pub fn set(&mut self, name: &str, value: f64) {
        let i = column(name).unwrap_or_else(|| panic!("metrics: no column {name:?}"));
        self.0[i] = Some(value);
    }

    /// The value of column `name`.
    pub fn get(&self, name: &str) -> Option<f64> {
        column(name).and_then(|i| self.0[i])
    }

    fn line(&self) -> String {
        let cells: Vec<String> = self
            .0
            .iter()
            .map(|v| v.map_or(String::new(), cell))
            .collect();
        cells.join(",")
    }
}

/// A value as `metrics.csv` prints it: six decimals, or an integer when that is what the six
/// decimals say. Printing the value read back from a cell gives the same cell, so that the
/// rows a resumed run keeps read as the interrupted run wrote them (`-0.000000` would come
/// back as `0`).
fn cell(x: f64) -> String {
    let six = format!("{x:.6}");
    match six.parse::<f64>() {
        Ok(r) if r.fract() == 0.0 && r.abs() < 1e15 => format!("{}", r as i64),
        _ => six,
    }
}

/// Index of column `name`.
pub fn column(name: &str) -> Option<usize> {
    COLUMNS.iter().position(|c| *c == name)
}

/// The rows of a `metrics.csv` written by this version or an earlier one (read only). Errors
/// name the file and the line.
pub fn read_rows(path: &Path) -> Result<Vec<MetricsRow>> {
    let text = std::fs::read_to_string(path).map_err(|e| TrainingError::io(path, e))?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    // An earlier version's file has the first columns of this one (columns are only ever
    // added at the end): its rows read with the newer columns empty.
    let known: Vec<&str> = header.split(',').collect();
    if known.len() > COLUMNS.len() || known != COLUMNS[..known.len()] {
        return Err(TrainingError::Corrupt(format!(
            "{}: header differs from this version's columns",
            path.display()
        )));
    }
    let mut rows = Vec::new();
    for (n, line) in lines.enumerate() {
        let mut row = MetricsRow::default();
        for (i, cell) in line.split(',').enumerate().take(COLUMNS.len()) {
            if !cell.is_empty() {
                row.0[i] = Some(cell.parse().map_err(|_| {
                    TrainingError::Corrupt(format!(
                        "{}: line {}: column {} is not a number: {cell:?}",
                        path.display(),
                        n + 2,
                        COLUMNS[i]
                    ))
                })?);
            }
        }
        rows.push(row);
    }
    Ok(rows)
}

/// `(iteration, value)` of every row that has `column` (an evaluation column is set only on
/// the iterations that evaluated).
pub fn series(rows: &[MetricsRow], column: &str) -> Vec<(u64, f64)> {
    rows.iter()
        .filter_map(|r| Some((r.get("iteration")? as u64, r.get(column)?)))
        .collect()
}

/// Appends rows to `metrics.csv`, keeping every row in memory for the plots.
#[derive(Debug)]
pub struct MetricsLog {
    path: PathBuf,
    rows: Vec<MetricsRow>,
}

impl MetricsLog {
    /// Opens `path`: an existing file's rows up to iteration `keep_up_to` are kept (the file
    /// is rewritten without later rows, e.g. after a resume), otherwise a new file with the
    /// header is started.
    pub fn open(path: &Path, keep_up_to: Option<u64>) -> Result<Self> {
        let mut rows = Vec::new();
        if let (Some(limit), true) = (keep_up_to, path.is_file()) {
            rows = read_rows(path)?;
            rows.retain(|row| row.get("iteration").is_some_and(|it| it <= limit as f64));
        }
        let log = MetricsLog {
            path: path.to_path_buf(),
            rows,
        };
        log.rewrite()?;
        Ok(log)
    }

    fn rewrite(&self) -> Result<()> {
        let mut text = COLUMNS.join(",");
        text.push('\n');
        for row in &self.rows {
            text.push_str(&row.line());
            text.push('\n');
        }
        Ok(foundobj_core::atomic::write_atomic_bytes(
            &self.path,
            text.as_bytes(),
        )?)
    }

    /// Appends `row` (flushed to disk).
    pub fn push(&mut self, row: MetricsRow) -> Result<()> {
        let mut file = std::fs::OpenOptions::new()
            .append(true)
            .open(&self.path)
            .map_err(|e| TrainingError::io(&self.path, e))?;
        writeln!(file, "{}", row.line()).map_err(|e| TrainingError::io(&self.path, e))?;
        self.rows.push(row);
        Ok(())
    }

    /// Every row so far.
    pub fn rows(&self) -> &[MetricsRow] {
        &self.rows
    }

    /// Fills the AP columns of the last row (an evaluation after the row was written) and
    /// rewrites the file.
    pub fn amend_last(&mut self, values: &[(&str, f64)]) -> Result<()> {
        if let Some(last) = self.rows.last_mut() {
            for (name, v) in values {
                last.set(name, *v);
            }
        }
        self.rewrite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_printed_cell_prints_the_same_when_read_back() {
        for x in [
            -1e-9,
            1e-9,
            0.0,
            -0.0,
            2.5,
            3.0,
            -7.0,
            1.9999999,
            0.1234567,
            1e16,
            f64::NAN,
        ] {
            let once = cell(x);
            let twice = cell(once.parse().unwrap());
            assert_eq!(once, twice, "{x}");
        }
        assert_eq!(cell(-1e-9), "0");
        assert_eq!(cell(2.5), "2.500000");
    }

    #[test]
    fn rows_round_trip_and_resume_truncates() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("metrics.csv");
        let mut log = MetricsLog::open(&path, None).unwrap();
        for it in 1..=3 {
            let mut row = MetricsRow::default();
            row.set("iteration", it as f64);
            row.set("success_rate", 0.25 * it as f64);
            log.push(row).unwrap();
        }
        log.amend_last(&[("pseudo_ap50", 0.5)]).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("iteration,elapsed_s,"));
        assert!(text.lines().next().unwrap().contains("success_rate"));
        assert_eq!(text.lines().count(), 4);
        let resumed = MetricsLog::open(&path, Some(2)).unwrap();
        assert_eq!(resumed.rows().len(), 2);
        assert_eq!(resumed.rows()[1].get("success_rate"), Some(0.5));
        assert_eq!(std::fs::read_to_string(&path).unwrap().lines().count(), 3);
    }

    #[test]
    fn an_earlier_versions_file_reads_with_the_newer_columns_empty() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("metrics.csv");
        let old = COLUMNS[..3].join(",");
        std::fs::write(&path, format!("{old}\n1,2.5,3\n")).unwrap();
        let rows = read_rows(&path).unwrap();
        assert_eq!(rows[0].get("elapsed_s"), Some(2.5));
        assert_eq!(rows[0].get("plan_s"), None);
        std::fs::write(&path, "iteration,bogus\n1,2\n").unwrap();
        assert!(read_rows(&path).is_err());
    }
}
