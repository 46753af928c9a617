//! Convergence measures of the coupling iterations, one per measured field (preCICE's
//! relative, absolute and residual-relative measures; see [`Convergence`]): a window converges
//! when every measure holds, diverges when a relative change passes the case's limit, and
//! keeps each field's history of relative changes for the error that names it.

use std::collections::BTreeMap;

use crate::CouplerError;
use crate::case::{Case, Convergence};
use crate::fields::{Field, index};

/// One field's measure.
struct Measure {
    params: Convergence,
    field: usize,
    /// ‖x̃¹ − x¹‖ of the window's first iteration.
    first: f64,
    /// ‖x̃ᵏ − xᵏ‖/‖x̃ᵏ‖ per iteration of the window.
    history: Vec<f64>,
    /// It held at the last evaluation.
    held: bool,
}

/// The measures of a run.
pub(crate) struct Measures {
    list: Vec<Measure>,
    divergence_limit: f64,
}

impl Measures {
    /// The case's measures over `fields` (validated names).
    pub fn new(case: &Case, fields: &[Field]) -> Self {
        Self {
            list: case
                .coupling
                .convergence
                .iter()
                .map(|c| Measure {
                    params: c.clone(),
                    field: index(fields, &c.field).expect("validated"),
                    first: 0.0,
                    history: Vec::new(),
                    held: false,
                })
                .collect(),
            divergence_limit: case.coupling.divergence_limit,
        }
    }

    /// A new window starts.
    pub fn start_window(&mut self) {
        for m in &mut self.list {
            m.history.clear();
            m.first = 0.0;
        }
    }

    /// Evaluates every measure after coupling iteration `k` of `step`; the relative changes go
    /// into `residuals`. True when all hold (a NaN change never does).
    ///
    /// # Errors
    /// [`CouplerError::Diverged`] when a relative change is not finite or passes the limit.
    pub fn evaluate(
        &mut self,
        fields: &[Field],
        step: u64,
        k: u32,
        residuals: &mut BTreeMap<String, f64>,
    ) -> Result<bool, CouplerError> {
        let mut all = true;
        residuals.clear();
        for m in &mut self.list {
            let (diff, norm) = fields[m.field].change();
            if k == 1 {
                m.first = diff;
            }
            let ratio = if norm > 0.0 { diff / norm } else { diff };
            m.history.push(ratio);
            residuals.insert(m.params.field.clone(), ratio);
            let p = &m.params;
            let limit = p.relative * norm + p.absolute + p.residual_relative * m.first;
            m.held = diff <= limit;
            all &= m.held;
            if !ratio.is_finite() || ratio > self.divergence_limit {
                return Err(CouplerError::Diverged {
                    step,
                    iteration: k,
                    detail: format!("relative change of `{}` is {ratio:.3e}", p.field),
                });
            }
        }
        Ok(all)
    }

    /// The fields whose measure did not hold at the last evaluation, each with its history of
    /// relative changes in the window: "field `area` (…): relative change 1.2e-1 → 3.4e-3 → …".
    pub fn failing(&self) -> String {
        let mut out = Vec::new();
        for m in self.list.iter().filter(|m| !m.held) {
            let p = &m.params;
            let h: Vec<String> = m.history.iter().map(|r| format!("{r:.2e}")).collect();
            out.push(format!(
                "field `{}` (relative {:e}, absolute {:e}, residual_relative {:e}): relative change {}",
                p.field,
                p.relative,
                p.absolute,
                p.residual_relative,
                h.join(" → ")
            ));
        }
        out.join("; ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fields::fields_of;

    /// The spring-chain case with one measure on `x_interface`, its fields of length 1.
    fn setup(c: Convergence) -> (Measures, Vec<Field>) {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../cases/verify/spring-chain.toml");
        let mut case = Case::load(&path).unwrap();
        case.coupling.convergence = vec![c];
        case.coupling.acceleration.clear();
        let mut fields = fields_of(&case);
        for f in &mut fields {
            f.allocate(1);
        }
        (Measures::new(&case, &fields), fields)
    }

    /// Iteration k's output against the previous one: x̃ = `out`, x = `prev`.
    fn set(fields: &mut [Field], prev: f64, out: f64) {
        let f = index(fields, "x_interface").unwrap();
        fields[f].prev_raw[0] = prev;
        fields[f].raw[0] = out;
    }

    #[test]
    fn residual_relative_is_measured_against_the_first_iteration() {
        let (mut m, mut fields) = setup(Convergence {
            field: "x_interface".into(),
            relative: 0.0,
            absolute: 0.0,
            residual_relative: 1e-3,
        });
        let mut res = BTreeMap::new();
        m.start_window();
        // Changes 1, 1e-2, 5e-4 of a field of size ~10: only the last is ≤ 1e-3 × 1.
        set(&mut fields, 9.0, 10.0);
        assert!(!m.evaluate(&fields, 4, 1, &mut res).unwrap());
        set(&mut fields, 10.0, 10.01);
        assert!(!m.evaluate(&fields, 4, 2, &mut res).unwrap());
        assert!((res["x_interface"] - 0.01 / 10.01).abs() < 1e-12);
        let failing = m.failing();
        assert!(
            failing.contains("field `x_interface`") && failing.contains("1.00e-1 → 9.99e-4"),
            "{failing}"
        );
        set(&mut fields, 10.01, 10.0105);
        assert!(m.evaluate(&fields, 4, 3, &mut res).unwrap());
        assert!(m.failing().is_empty());
        // A new window measures against its own first iteration.
        m.start_window();
        set(&mut fields, 10.0, 10.0004);
        assert!(!m.evaluate(&fields, 5, 1, &mut res).unwrap());
    }

    #[test]
    fn relative_and_absolute_limits_add_and_divergence_is_an_error() {
        let (mut m, mut fields) = setup(Convergence {
            field: "x_interface".into(),
            relative: 1e-3,
            absolute: 1e-2,
            residual_relative: 0.0,
        });
        let mut res = BTreeMap::new();
        m.start_window();
        // ‖Δ‖ = 0.015 ≤ 1e-3 × 10 + 1e-2 = 0.02, not ≤ either alone.
        set(&mut fields, 10.015, 10.0);
        assert!(m.evaluate(&fields, 0, 1, &mut res).unwrap());
        set(&mut fields, 10.025, 10.0);
        assert!(!m.evaluate(&fields, 0, 2, &mut res).unwrap());
        set(&mut fields, 0.0, f64::NAN);
        let e = m.evaluate(&fields, 0, 3, &mut res).unwrap_err();
        assert!(
            e.to_string()
                .contains("diverged at step 0, coupling iteration 3"),
            "{e}"
        );
    }
}
