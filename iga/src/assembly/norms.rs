//! Error norms of a discrete field against an exact one (L², H¹ seminorm).

use super::*;

/// Errors of a discrete field against an exact solution: returns (‖u − uₕ‖_L², |u − uₕ|_H¹) with
/// `quad_extra` more Gauss points per direction than the degree needs (p + 1 + extra), for a
/// scalar field with coefficients `c` (one per control point).
///
/// # Errors
/// [`IgaError::Jacobian`].
pub fn error_norms(
    mp: &Multipatch,
    c: &[f64],
    quad_extra: usize,
    exact: impl Fn([f64; 3]) -> (f64, [f64; 3]),
) -> Result<(f64, f64), IgaError> {
    let (mut l2, mut h1) = (0.0, 0.0);
    let mut ev: Option<ElementEval> = None;
    for el in elements(mp) {
        if ev.as_ref().is_none_or(|e| e.patch() != el.patch) {
            let p = &mp.patches()[el.patch];
            let deg: [usize; 3] = std::array::from_fn(|d| p.knots()[d].degree());
            ev = Some(ElementEval::new(
                mp,
                el.patch,
                deg.map(|p| p + 1 + quad_extra),
            ));
        }
        let e = ev.as_mut().expect("set");
        e.compute(mp, &el)?;
        for q in 0..e.num_points() {
            let (u, g) = exact(e.x(q));
            let uh = e.interpolate(q, c, 1, 0);
            let gh = e.interpolate_gradient(q, c, 1, 0);
            l2 += (u - uh).powi(2) * e.dx(q);
            h1 += ((g[0] - gh[0]).powi(2) + (g[1] - gh[1]).powi(2) + (g[2] - gh[2]).powi(2))
                * e.dx(q);
        }
    }
    Ok((l2.sqrt(), h1.sqrt()))
}
