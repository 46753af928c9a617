//! The row format of a participant program's verification checks (`<role>-proc verify
//! [CHECK…] [--quick] [--json]`), which `valsalva verify` reads, and the `main` that runs them.

use std::process::ExitCode;

/// One checked quantity.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Check {
    /// Check name.
    pub case: String,
    /// What was measured.
    pub quantity: String,
    /// Measured value.
    pub computed: f64,
    /// Reference value.
    pub reference: f64,
    /// Error measure: relative, or absolute when the reference is 0.
    pub error: f64,
    /// Largest accepted error (∞ for a row that is reported, not asserted; JSON `null`).
    #[serde(with = "unbounded")]
    pub tolerance: f64,
    /// Within tolerance.
    pub pass: bool,
}

/// An f64 whose infinity travels as JSON `null` (which JSON has no number for).
mod unbounded {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
    }
}

impl Check {
    /// A row: the error is relative to `reference` (absolute when it is 0).
    pub fn new(
        case: &str,
        quantity: String,
        computed: f64,
        reference: f64,
        tolerance: f64,
    ) -> Self {
        let error = if reference == 0.0 {
            computed.abs()
        } else {
            ((computed - reference) / reference).abs()
        };
        Self {
            case: case.into(),
            quantity,
            computed,
            reference,
            error,
            tolerance,
            pass: error <= tolerance,
        }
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
    failed |= rows.iter().any(|r| !r.pass);
    if json {
        println!("{}", serde_json::to_string(&rows).expect("rows serialize"));
    } else {
        for r in &rows {
            println!(
                "{:<12} {:<70} {:>14.6e} {:>14.6e} {:>10.3e} {:>9.1e} {}",
                r.case,
                r.quantity,
                r.computed,
                r.reference,
                r.error,
                r.tolerance,
                if r.pass { "pass" } else { "FAIL" }
            );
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
    fn a_reported_row_round_trips_through_json() {
        let rows = vec![
            Check::new("c", "asserted".into(), 1.01, 1.0, 0.02),
            Check::new("c", "reported".into(), 3.0, 1.0, f64::INFINITY),
        ];
        let text = serde_json::to_string(&rows).unwrap();
        let back: Vec<Check> = serde_json::from_str(&text).unwrap();
        assert_eq!(back, rows);
        assert!(back[1].pass && back[1].tolerance.is_infinite());
    }
}
