//! Cutting planes: the velocity sampled on a square grid in a plane through the lumen (what
//! a PC-MRI slice measures) and the flow rate through the plane's section.
//!
//! The grid has `samples` × `samples` points spaced h = 2·`half_width`/(samples − 1), centred
//! at `origin`, spanned by two unit vectors orthogonal to `normal`. Each point is located in
//! the fluid mesh once; points outside the lumen sample to zero. The flow rate is the
//! trapezoidal rule on the grid of the velocity extended by zero outside the lumen,
//! Q = h² Σ_k u(x_k)·n, which a no-slip wall keeps continuous, so the rule keeps its
//! second order (the grid must cover the section: its edges outside the lumen).

use iga::output::{CellKind, Tessellation};

use crate::FluidError;
use crate::solver::{FluidSolver, PointRow};

/// A square grid in a plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    /// Centre (cm).
    pub origin: [f64; 3],
    /// Normal (the direction of positive flow rate); normalized on use.
    pub normal: [f64; 3],
    /// Half the grid's side (cm).
    pub half_width: f64,
    /// Points per side (≥ 2).
    pub samples: usize,
}

/// A plane's grid located in the fluid mesh.
#[derive(Clone, Debug)]
pub struct PlaneSampler {
    normal: [f64; 3],
    spacing: f64,
    points: Vec<[f64; 3]>,
    inside: usize,
    /// The grid points' basis rows (empty outside the lumen) and the cells inside it.
    tessellation: Tessellation,
}

impl PlaneSampler {
    /// Locates the grid of `plane` in the solver's current mesh.
    ///
    /// # Errors
    /// [`FluidError::Parameter`] naming `plane` for a zero or non-finite normal, a
    /// non-positive size, fewer than 2 samples, or a grid with no point in the lumen.
    pub fn new(solver: &mut FluidSolver, plane: Plane) -> Result<Self, FluidError> {
        let nrm = plane.normal.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(nrm.is_finite() && nrm > 0.0) {
            return Err(FluidError::parameter(
                "plane.normal",
                format!("must be a non-zero finite vector, got {:?}", plane.normal),
            ));
        }
        if !(plane.half_width.is_finite() && plane.half_width > 0.0) || plane.samples < 2 {
            return Err(FluidError::parameter(
                "plane",
                format!(
                    "needs half_width > 0 and samples ≥ 2, got {} and {}",
                    plane.half_width, plane.samples
                ),
            ));
        }
        if plane.origin.iter().any(|v| !v.is_finite()) {
            return Err(FluidError::parameter("plane.origin", "must be finite"));
        }
        let n = plane.normal.map(|v| v / nrm);
        // e1: the axis least aligned with n, made orthogonal to it; e2 = n × e1.
        let k = (0..3)
            .min_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs()))
            .expect("three axes");
        let mut e1 = [0.0; 3];
        e1[k] = 1.0;
        let d = e1[0] * n[0] + e1[1] * n[1] + e1[2] * n[2];
        let e1 = normalize([e1[0] - d * n[0], e1[1] - d * n[1], e1[2] - d * n[2]]);
        let e2 = [
            n[1] * e1[2] - n[2] * e1[1],
            n[2] * e1[0] - n[0] * e1[2],
            n[0] * e1[1] - n[1] * e1[0],
        ];
        let m = plane.samples;
        let h = 2.0 * plane.half_width / (m - 1) as f64;
        let mut points = Vec::with_capacity(m * m);
        for j in 0..m {
            for i in 0..m {
                let (a, b) = (
                    -plane.half_width + i as f64 * h,
                    -plane.half_width + j as f64 * h,
                );
                points.push(std::array::from_fn(|c| {
                    plane.origin[c] + a * e1[c] + b * e2[c]
                }));
            }
        }
        let rows: Vec<Option<PointRow>> = points.iter().map(|&x| solver.point_row(x)).collect();
        if rows.iter().all(Option::is_none) {
            return Err(FluidError::parameter(
                "plane",
                format!(
                    "no point of the grid centred at {:?} lies in the lumen",
                    plane.origin
                ),
            ));
        }
        let mut cells = Vec::new();
        for j in 0..m - 1 {
            for i in 0..m - 1 {
                let c = [
                    i + m * j,
                    i + 1 + m * j,
                    i + 1 + m * (j + 1),
                    i + m * (j + 1),
                ];
                if c.iter().all(|&k| rows[k].is_some()) {
                    cells.extend(c.map(|k| k as i64));
                }
            }
        }
        let inside = rows.iter().filter(|r| r.is_some()).count();
        let rows: Vec<(Vec<usize>, Vec<f64>)> = rows
            .into_iter()
            .map(|r| r.map_or((Vec::new(), Vec::new()), |r| (r.nodes, r.values)))
            .collect();
        let tessellation = Tessellation::from_rows(CellKind::Quadrilateral, &rows, cells);
        Ok(Self {
            normal: n,
            spacing: h,
            points,
            inside,
            tessellation,
        })
    }

    /// The grid points (row by row).
    pub fn points(&self) -> &[[f64; 3]] {
        &self.points
    }

    /// How many grid points lie in the lumen.
    pub fn inside(&self) -> usize {
        self.inside
    }

    /// The grid as quadrilaterals joining points inside the lumen, sampling fields by their
    /// basis rows (for an XDMF writer).
    pub fn tessellation(&self) -> &Tessellation {
        &self.tessellation
    }

    /// Flow rate (cm³/s) through the plane along its normal for the coefficients `up`
    /// (4 per control point).
    pub fn flow_rate(&self, up: &[f64]) -> f64 {
        let mut v = Vec::new();
        self.tessellation.sample(up, 4, &mut v);
        let h2 = self.spacing * self.spacing;
        v.chunks(4)
            .map(|c| (0..3).map(|k| c[k] * self.normal[k]).sum::<f64>())
            .sum::<f64>()
            * h2
    }
}

fn normalize(v: [f64; 3]) -> [f64; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    v.map(|x| x / n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::NewtonParams;
    use crate::verify::pipe;
    use crate::vms::{Fluid, Stabilization};

    /// Steady Poiseuille flow in the pipe R 0.5, L 5 at Re 20.
    fn poiseuille() -> FluidSolver {
        let mut s = FluidSolver::new(
            pipe(0.5, 5.0, 3, 10),
            Fluid::BLOOD,
            Stabilization::default(),
        )
        .unwrap();
        let f = Fluid::BLOOD;
        let umax = 2.0 * 20.0 * f.viscosity / (f.density * 1.0);
        s.set_velocity(&["inlet"], |x| {
            [
                0.0,
                0.0,
                umax * (1.0 - 4.0 * (x[0] * x[0] + x[1] * x[1])).max(0.0),
            ]
        })
        .unwrap();
        s.set_velocity(&["lumen"], |_| [0.0; 3]).unwrap();
        s.add_traction("outlet", 0.0, 0.5).unwrap();
        s.solve_steady(&NewtonParams::default()).unwrap();
        s
    }

    #[test]
    fn plane_flow_rate_converges_at_second_order_to_the_section_flux() {
        let mut s = poiseuille();
        let q = s.flow_rate("outlet").unwrap();
        let mut rates = Vec::new();
        for samples in [21, 41, 81, 161] {
            let p = PlaneSampler::new(
                &mut s,
                Plane {
                    origin: [0.01, -0.02, 2.5],
                    normal: [0.0, 0.0, 2.0],
                    half_width: 0.55,
                    samples,
                },
            )
            .unwrap();
            rates.push(p.flow_rate(s.state()));
        }
        eprintln!("{rates:?} vs {q}");
        // Successive differences shrink fourfold per halving of the spacing (the kink of
        // the zero extension at the wall makes single ratios irregular: average two).
        let d: Vec<f64> = rates.windows(2).map(|w| (w[1] - w[0]).abs()).collect();
        let order = (d[0] / d[2]).log2() / 2.0;
        assert!(order > 1.7, "order {order}, {rates:?}");
        // The limit is the discrete section flux, which equals the outlet's up to the
        // stabilized scheme's mass error (PSPG: not conservative section by section).
        assert!((rates[3] / q - 1.0).abs() < 1e-3, "{rates:?} vs {q}");
    }

    #[test]
    fn wall_shear_stress_of_poiseuille_flow() {
        let s = poiseuille();
        let q = s.flow_rate("outlet").unwrap();
        let (mu, r) = (Fluid::BLOOD.viscosity, 0.5);
        let exact = 4.0 * mu * q / (std::f64::consts::PI * r * r * r);
        let tau = s.wall_shear_stress_of("lumen", s.state()).unwrap();
        let (x, _) = s.mesh().global_points();
        let mut worst: f64 = 0.0;
        let mut count = 0;
        for a in s.mesh().boundary_nodes("lumen").unwrap() {
            if x[a][2] > 1.0 && x[a][2] < 4.0 {
                let t = [tau[3 * a], tau[3 * a + 1], tau[3 * a + 2]];
                worst = worst.max((t[2] / exact - 1.0).abs());
                worst = worst.max(t[0].hypot(t[1]) / exact);
                count += 1;
            }
        }
        assert!(count > 50);
        assert!(worst < 1e-2, "worst relative WSS error {worst}");
    }

    #[test]
    fn a_plane_outside_the_lumen_is_refused() {
        let mut s = poiseuille();
        let err = PlaneSampler::new(
            &mut s,
            Plane {
                origin: [5.0, 5.0, 2.5],
                normal: [0.0, 0.0, 1.0],
                half_width: 0.1,
                samples: 5,
            },
        )
        .unwrap_err();
        assert!(err.to_string().contains("no point"), "{err}");
    }
}
