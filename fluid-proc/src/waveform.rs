//! A pressure given as a function of time by a table: the left-ventricular pressure at the
//! inlet over a cardiac cycle (paper §3.3: the LV pressure of Yap et al., peak 127 mmHg at
//! 0.25 s of a 0.86 s period), or any other pressure history of a traction face.
//!
//! ```toml
//! [[participant.params.boundary]]
//! face = "inlet"
//! kind = "pressure"
//! table_mmhg = [[0.0, 8.0], [0.05, 80.0], [0.25, 127.0], [0.4, 70.0]]   # (t s, p mmHg)
//! period = 0.86            # optional: t is taken modulo the period
//! ```
//! Between rows p(t) is linear, outside the rows constant (the first or the last value); with
//! a period, t mod period is looked up. The fluid applies p at the level of its tractions,
//! t_n + αf Δt.
//!
//! The rows may instead come from a CSV file, `table_csv = "lv-pressure.csv"` (relative to the
//! case file): two columns, t in s and p in mmHg, under one header row; lines starting with
//! `#` are comments ([`read_csv_mmhg`]). `cases/valve/lv-pressure.csv` is the LV waveform the
//! valve cases use.

use std::path::Path;

use crate::FluidError;
use crate::participant::MMHG;

/// The rows (t in s, p in mmHg) of a CSV file: one header row, then two numeric columns per
/// row; `#` starts a comment line. `field` names the case field in errors.
///
/// # Errors
/// [`FluidError::Parameter`] naming the file and its line for a file that cannot be read, a
/// row without two columns or a column that is not a number. The rows' own checks (times that
/// increase, finite values) are [`PressureTable::from_mmhg`]'s.
pub fn read_csv_mmhg(path: &Path, field: &str) -> Result<Vec<[f64; 2]>, FluidError> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        FluidError::parameter(field, format!("{}: cannot read: {e}", path.display()))
    })?;
    // The file's line of a record: the first line at or after its byte offset that is not a
    // comment (the reader's own line count leaves comments out, and a record's offset is where
    // the comments before it begin).
    let line_of = |byte: u64| {
        let start = usize::try_from(byte).unwrap_or(usize::MAX).min(text.len());
        let first = text[..start].matches('\n').count() + 1;
        let skipped = text[start..]
            .lines()
            .take_while(|l| l.trim_start().starts_with('#'))
            .count();
        first + skipped
    };
    let at = |byte: Option<u64>, what: String| {
        let place = byte.map(|b| format!(":{}", line_of(b))).unwrap_or_default();
        FluidError::parameter(field, format!("{}{place}: {what}", path.display()))
    };
    let mut reader = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let mut rows = Vec::new();
    for record in reader.records() {
        let record =
            record.map_err(|e| at(e.position().map(csv::Position::byte), e.to_string()))?;
        let byte = record.position().map(csv::Position::byte);
        if record.len() != 2 {
            return Err(at(
                byte,
                format!(
                    "a row is `t_s, p_mmhg`; this one has {} columns",
                    record.len()
                ),
            ));
        }
        let mut row = [0.0; 2];
        for (k, v) in row.iter_mut().enumerate() {
            *v = record[k]
                .parse()
                .map_err(|_| at(byte, format!("`{}` is not a number", &record[k])))?;
        }
        rows.push(row);
    }
    Ok(rows)
}

/// A piecewise-linear pressure history p(t), in dyn/cm² (converted from mmHg on input).
#[derive(Clone, Debug, PartialEq)]
pub struct PressureTable {
    t: Vec<f64>,
    p: Vec<f64>,
    period: Option<f64>,
}

impl PressureTable {
    /// From rows (t in s, p in mmHg) and an optional period in s; `field` names the case field
    /// in errors.
    ///
    /// # Errors
    /// [`FluidError::Parameter`] for no rows, a non-finite entry, times that do not increase,
    /// or a period that is not positive or shorter than the table.
    pub fn from_mmhg(
        rows: &[[f64; 2]],
        period: Option<f64>,
        field: &str,
    ) -> Result<Self, FluidError> {
        if rows.is_empty() {
            return Err(FluidError::parameter(
                field,
                "a table needs at least one row",
            ));
        }
        for (i, r) in rows.iter().enumerate() {
            if !(r[0].is_finite() && r[1].is_finite()) {
                return Err(FluidError::parameter(
                    field,
                    format!("row {i} holds a non-finite value: {r:?}"),
                ));
            }
            if i > 0 && r[0] <= rows[i - 1][0] {
                return Err(FluidError::parameter(
                    field,
                    format!(
                        "times must increase: row {i} (t = {}) after t = {}",
                        r[0],
                        rows[i - 1][0]
                    ),
                ));
            }
        }
        if let Some(tp) = period {
            let last = rows[rows.len() - 1][0];
            if !(tp.is_finite() && tp > 0.0) || last > tp || rows[0][0] < 0.0 {
                return Err(FluidError::parameter(
                    field,
                    format!(
                        "the period ({tp} s) must be positive and hold the table's times \
                         ({} … {last} s)",
                        rows[0][0]
                    ),
                ));
            }
        }
        Ok(Self {
            t: rows.iter().map(|r| r[0]).collect(),
            p: rows.iter().map(|r| r[1] * MMHG).collect(),
            period,
        })
    }

    /// p(t) in dyn/cm².
    pub fn at(&self, t: f64) -> f64 {
        let t = match self.period {
            Some(tp) => t.rem_euclid(tp),
            None => t,
        };
        let i = self.t.partition_point(|&ti| ti <= t);
        if i == 0 {
            self.p[0]
        } else if i == self.t.len() {
            self.p[self.t.len() - 1]
        } else {
            let (t0, t1) = (self.t[i - 1], self.t[i]);
            self.p[i - 1] + (self.p[i] - self.p[i - 1]) * (t - t0) / (t1 - t0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_is_linear_between_rows_constant_outside_and_periodic() {
        let tab =
            PressureTable::from_mmhg(&[[0.0, 10.0], [0.25, 127.0], [0.5, 27.0]], Some(0.86), "t")
                .unwrap();
        let mm = |t: f64| tab.at(t) / MMHG;
        assert!((mm(0.125) - 68.5).abs() < 1e-12);
        assert!((mm(0.375) - 77.0).abs() < 1e-12);
        assert!((mm(0.7) - 27.0).abs() < 1e-12);
        // One period later, the same pressure.
        assert!((mm(0.86 + 0.125) - 68.5).abs() < 1e-9);
        let once = PressureTable::from_mmhg(&[[0.1, 5.0], [0.2, 15.0]], None, "t").unwrap();
        assert_eq!(once.at(0.0), 5.0 * MMHG);
        assert_eq!(once.at(3.0), 15.0 * MMHG);
    }

    #[test]
    fn the_shipped_lv_waveform_reads_as_its_figures_say() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases/valve/lv-pressure.csv");
        let rows = read_csv_mmhg(&path, "table_csv").unwrap();
        let tab = PressureTable::from_mmhg(&rows, Some(0.86), "table_csv").unwrap();
        let mm = |t: f64| tab.at(t) / MMHG;
        // The paper's stated figures: the peak, 127 mmHg at 0.25 s, and the period.
        let (peak_t, peak) = (0..=8600)
            .map(|i| f64::from(i) * 1e-4)
            .map(|t| (t, mm(t)))
            .fold((0.0, f64::MIN), |a, b| if b.1 > a.1 { b } else { a });
        assert!((peak - 127.0).abs() < 1e-9 && (peak_t - 0.25).abs() < 1e-9);
        assert!((mm(0.1) - mm(0.96)).abs() < 1e-9);
        // Ejection from the aortic 80 mmHg at t = 0, near 0 by 0.4 s, a few mmHg of filling
        // in diastole, the isovolumic contraction back to 80 mmHg, continuous over the period.
        assert_eq!(mm(0.0), 80.0);
        assert!(mm(0.4) < 5.0);
        assert!((430..=800).all(|i| (0.5..10.0).contains(&mm(f64::from(i) * 1e-3))));
        assert!((mm(0.0) - mm(0.86 - 1e-12)).abs() < 1e-6);
    }

    #[test]
    fn a_bad_csv_names_the_file_and_the_line() {
        let dir = std::env::temp_dir().join(format!("vs-waveform-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("bad.csv");
        std::fs::write(&f, "t_s,p_mmhg\n0.0,8\n# a comment\n0.1,eighty\n").unwrap();
        let e = read_csv_mmhg(&f, "boundary[1].table_csv")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("boundary[1].table_csv") && e.contains("bad.csv:4") && e.contains("eighty"),
            "{e}"
        );
        std::fs::write(&f, "t_s,p_mmhg\n0.0,8,9\n").unwrap();
        let e = read_csv_mmhg(&f, "f").unwrap_err().to_string();
        assert!(e.contains("columns") || e.contains("fields"), "{e}");
        let e = read_csv_mmhg(&dir.join("none.csv"), "f")
            .unwrap_err()
            .to_string();
        assert!(e.contains("none.csv") && e.contains("cannot read"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_tables_are_refused_with_the_field_named() {
        let e = PressureTable::from_mmhg(&[[0.0, 1.0], [0.0, 2.0]], None, "boundary[0].table_mmhg")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("boundary[0].table_mmhg") && e.contains("increase"),
            "{e}"
        );
        let e = PressureTable::from_mmhg(&[[0.0, 1.0], [1.0, 2.0]], Some(0.86), "f")
            .unwrap_err()
            .to_string();
        assert!(e.contains("period"), "{e}");
        assert!(PressureTable::from_mmhg(&[], None, "f").is_err());
        assert!(PressureTable::from_mmhg(&[[0.0, f64::NAN]], None, "f").is_err());
    }
}
