//! The row format of a participant program's verification checks (`<role>-proc verify
//! [CHECK…] [--quick] [--json]`), which `valsalva verify` reads, and the `main` that runs them.

use std::process::ExitCode;

/// How a row came out.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Within its tolerance and its regression guard.
    Pass,
    /// Outside one of them.
    Fail,
    /// Only reported: no tolerance is asserted.
    Reported,
}

/// One checked quantity: a value against its reference, judged by the tolerance the reference
/// comes with (published, or derived and stated) and by a regression guard, the accuracy the
/// row reached when it was written times about 3, so that a change that makes a result ten
/// times worse fails even where the published tolerance is loose.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Check {
    /// Check name.
    pub case: String,
    /// What was measured.
    pub quantity: String,
    /// Measured value.
    pub computed: f64,
    /// Reference value (for an at-most row: the limit).
    pub reference: f64,
    /// |computed − reference| / |reference|, absolute when the reference is 0; for an
    /// at-most row (computed − reference)/|reference|.
    pub error: f64,
    /// Largest accepted error (`None`: a reported row; 0 for an at-most row).
    pub tolerance: Option<f64>,
    /// The regression guard on the error, if the row has one.
    pub guard: Option<f64>,
    /// How it came out.
    pub status: Status,
}

impl Check {
    /// A row that passes when the error against `reference` (relative, absolute when the
    /// reference is 0) is at most `tolerance`; an infinite tolerance makes it a
    /// [reported](Self::reported) row.
    pub fn new(
        case: &str,
        quantity: impl Into<String>,
        computed: f64,
        reference: f64,
        tolerance: f64,
    ) -> Self {
        let error = if reference == 0.0 {
            computed.abs()
        } else {
            ((computed - reference) / reference).abs()
        };
        let reported = tolerance.is_infinite();
        let mut c = Self {
            case: case.into(),
            quantity: quantity.into(),
            computed,
            reference,
            error,
            tolerance: (!reported).then_some(tolerance),
            guard: None,
            status: if reported {
                Status::Reported
            } else {
                Status::Pass
            },
        };
        c.judge();
        c
    }

    /// A row that passes when `computed ≤ limit` (an iteration count, a leak).
    pub fn at_most(case: &str, quantity: impl Into<String>, computed: f64, limit: f64) -> Self {
        let mut c = Self::new(case, quantity, computed, limit, 0.0);
        c.error = (computed - limit) / limit.abs().max(f64::MIN_POSITIVE);
        c.judge();
        c
    }

    /// A row that is reported against `reference`, not asserted.
    pub fn reported(
        case: &str,
        quantity: impl Into<String>,
        computed: f64,
        reference: f64,
    ) -> Self {
        Self::new(case, quantity, computed, reference, f64::INFINITY)
    }

    fn judge(&mut self) {
        if self.status == Status::Reported {
            return;
        }
        // (An at-most row's error is ≤ 0 when it holds.)
        let ok = self.tolerance.is_none_or(|t| self.error <= t)
            && self.guard.is_none_or(|g| self.error.abs() <= g);
        self.status = if ok { Status::Pass } else { Status::Fail };
    }

    /// Adds the regression guard: |error| must also stay at most `guard` (about 3 × the error
    /// reached when the row was written).
    pub fn guard(mut self, guard: f64) -> Self {
        self.guard = Some(guard);
        self.judge();
        self
    }

    /// Not failed (passed, or only reported).
    pub fn pass(&self) -> bool {
        self.status != Status::Fail
    }

    /// The row as one line of the table: case, quantity, computed, reference, error,
    /// tolerance (`-` for a reported row), guard, and `pass`, `FAIL` or `reported`.
    pub fn line(&self) -> String {
        let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1e}"));
        format!(
            "{:<14} {:<72} {:>14.6e} {:>14.6e} {:>10.3e} {:>8} {:>8} {}",
            self.case,
            self.quantity,
            self.computed,
            self.reference,
            self.error,
            opt(self.tolerance),
            opt(self.guard),
            match self.status {
                Status::Pass => "pass",
                Status::Fail => "FAIL",
                Status::Reported => "reported",
            }
        )
    }
}

/// `PROGRAM verify [CHECK…] [--quick] [--json]`: runs the named checks (all of `checks` by
/// default) with `run(name, quick)`, prints a table (or one JSON array of [`Check`]s) and
/// exits non-zero if one fails or errs.
pub fn main<E: std::fmt::Display>(
    program: &str,
    args: &[String],
    checks: &[&str],
    run: impl Fn(&str, bool) -> Result<Vec<Check>, E>,
) -> ExitCode {
    let quick = args.iter().any(|a| a == "--quick");
    let json = args.iter().any(|a| a == "--json");
    let names: Vec<&str> = args
        .iter()
        .filter(|a| !a.starts_with("--"))
        .map(String::as_str)
        .collect();
    let names = if names.is_empty() {
        checks.to_vec()
    } else {
        names
    };
    let mut rows = Vec::new();
    let mut failed = false;
    for name in names {
        match run(name, quick) {
            Ok(r) => rows.extend(r),
            Err(e) => {
                eprintln!("{program} verify {name}: {e}");
                failed = true;
            }
        }
    }
    failed |= rows.iter().any(|r| !r.pass());
    if json {
        println!("{}", serde_json::to_string(&rows).expect("rows serialize"));
    } else {
        for r in &rows {
            println!("{}", r.line());
        }
    }
    if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_judged_by_tolerance_and_guard_and_reported_rows_are_not_passes() {
        let a = Check::new("c", "asserted", 1.01, 1.0, 0.02);
        assert_eq!(a.status, Status::Pass);
        // Within the published 2 % but ten times worse than the 0.1 % reached: fails.
        let b = Check::new("c", "regressed", 1.01, 1.0, 0.02).guard(3e-3);
        assert_eq!(b.status, Status::Fail);
        let c = Check::reported("c", "reported", 3.0, 1.0);
        assert_eq!(c.status, Status::Reported);
        assert!(c.pass() && c.line().ends_with("reported"));
        let d = Check::at_most("c", "iterations", 8.56, 8.6);
        assert_eq!(d.status, Status::Pass);
        assert_eq!(
            Check::at_most("c", "iterations", 9.0, 8.6).status,
            Status::Fail
        );
        let rows = vec![a, b, c, d];
        let text = serde_json::to_string(&rows).unwrap();
        assert!(text.contains("\"status\":\"reported\"") && text.contains("\"tolerance\":null"));
        let back: Vec<Check> = serde_json::from_str(&text).unwrap();
        assert_eq!(back, rows);
    }
}
