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

use crate::FluidError;
use crate::participant::MMHG;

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
