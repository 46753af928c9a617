//! The Schäfer–Turek 3D-1Z benchmark's accepted ranges and its check.

use super::*;

/// The benchmark's accepted ranges (low, high) of c_D, c_L and Δp.
pub(super) const SCHAFER_TUREK_RANGES: [(&str, f64, f64); 3] = [
    ("c_D", 6.05, 6.25),
    ("c_L", 0.008, 0.010),
    ("Δp", 0.165, 0.175),
];

pub(super) fn schafer_turek_check(quick: bool) -> Result<Vec<Check>, FluidError> {
    use crate::schafer_turek::{Resolution, run};
    // (level, lift asserted)
    let levels: &[(u32, bool)] = if quick {
        &[(0, false)]
    } else {
        &[(0, false), (1, true), (2, true)]
    };
    let mut out = Vec::new();
    for &(level, lift) in levels {
        let r = run(Resolution::level(level), &NewtonParams::default())?;
        let mesh = format!("{} elements, {} unknowns", r.elements, r.dofs);
        for (k, (name, lo, hi)) in SCHAFER_TUREK_RANGES.into_iter().enumerate() {
            let value = [r.drag, r.lift, r.pressure_drop][k];
            let mid = 0.5 * (lo + hi);
            let tol = if k == 1 && !lift {
                f64::INFINITY
            } else {
                (hi - lo) / (2.0 * mid)
            };
            out.push(Check::new(
                "schafer-turek",
                format!("{name} in [{lo}, {hi}], {mesh}"),
                value,
                mid,
                tol,
            ));
        }
        out.push(Check::new(
            "schafer-turek",
            format!("outflow, {mesh}"),
            r.flow.1,
            r.flow.0,
            1e-6,
        ));
    }
    Ok(out)
}
