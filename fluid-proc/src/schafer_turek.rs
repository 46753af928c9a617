//! The 3-D benchmark of Schäfer & Turek (1996), case 3D-1Z: steady flow at Re 20 past a
//! circular cylinder spanning a channel of square section, the standard check of drag, lift
//! and pressure drop for incompressible solvers.
//!
//! Data (dimensionless, ρ = 1, ν = 10⁻³): channel [0, 2.5] × [0, 0.41] × [0, 0.41], cylinder of
//! diameter D = 0.1 along z through (0.5, 0.2); inflow u = 16 U_m y z (H − y)(H − z)/H⁴ e_x with
//! U_m = 0.45 and H = 0.41 (mean Ū = 4U_m/9 = 0.2, Re = ŪD/ν = 20), no slip on the walls and
//! the cylinder, a traction-free outlet. Measured:
//! c_D = 2F_x/(ρŪ²DH), c_L = 2F_y/(ρŪ²DH) with F the force of the fluid on the cylinder, and
//! Δp = p(0.45, 0.2, 0.205) − p(0.55, 0.2, 0.205). The benchmark's accepted ranges are
//! c_D ∈ [6.05, 6.25], c_L ∈ [0.008, 0.010], Δp ∈ [0.165, 0.175]; Braack & Richter (2006)
//! give 6.18533, 0.009401, 0.17008 on fine meshes.
//!
//! ## Mesh
//! Six quadratic NURBS patches, extruded along z: four ring patches between the exact circle
//! (rational quadratic arcs) and the sides of the box [0.3, 0.7] × [0, 0.41] around it, joined at
//! radial seams through the box's corners, an upstream block [0, 0.3] and a downstream block
//! [0.7, 2.5]. Radial knots are graded towards the cylinder and the downstream block's knots
//! towards it, by the fixed maps t ↦ (e^{βt} − 1)/(e^{β} − 1), so refinement levels sample
//! the same grading.

use std::collections::BTreeMap;

use iga::knots::KnotVector;
use iga::multipatch::{Interface, Multipatch, PatchFace, arc, pf, ring_patch};
use iga::volume::NurbsVolume;

use crate::FluidError;
use crate::solver::{FluidSolver, NewtonParams};
use crate::vms::{Fluid, Stabilization};

/// Channel height and width H.
pub const H: f64 = 0.41;
/// Channel length.
pub const LENGTH: f64 = 2.5;
/// Cylinder centre (x, y).
pub const CENTRE: [f64; 2] = [0.5, 0.2];
/// Cylinder diameter.
pub const D: f64 = 0.1;
/// Peak inflow velocity U_m.
pub const U_MAX: f64 = 0.45;
/// The fluid: ρ = 1, μ = ν = 10⁻³.
pub const FLUID: Fluid = Fluid {
    density: 1.0,
    viscosity: 1e-3,
};

/// Element counts of one mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Resolution {
    /// Elements along each quarter of the cylinder (and across the channel in the blocks).
    pub around: usize,
    /// Elements from the cylinder to the box.
    pub radial: usize,
    /// Elements of the upstream block along x.
    pub upstream: usize,
    /// Elements of the downstream block along x.
    pub downstream: usize,
    /// Elements along the cylinder (z).
    pub span: usize,
}

impl Resolution {
    /// Level `k` of the sequence used by the check: counts × 1.5^k from
    /// (6, 6, 3, 14, 8).
    pub fn level(k: u32) -> Self {
        let s = 1.5f64.powi(k as i32);
        let n = |a: f64| (a * s).round() as usize;
        Self {
            around: n(6.0),
            radial: n(6.0),
            upstream: n(3.0),
            downstream: n(14.0),
            span: n(8.0),
        }
    }
}

/// Grading exponent of the radial knots (first element ≈ 1/11 of the ring's depth at 6).
const BETA_RADIAL: f64 = 1.34;
/// Grading exponent of the downstream block's knots.
const BETA_DOWNSTREAM: f64 = 1.96;

/// Interior knots (e^{βk/n} − 1)/(e^{β} − 1), k = 1 … n − 1 (uniform for β = 0).
fn graded(n: usize, beta: f64) -> Vec<f64> {
    (1..n)
        .map(|k| {
            let t = k as f64 / n as f64;
            if beta == 0.0 {
                t
            } else {
                (beta * t).exp_m1() / beta.exp_m1()
            }
        })
        .collect()
}

/// A straight edge from `a` to `b` parametrized like a quadratic arc (weights 1, √2/2, 1), so
/// that it matches the ring patch beside it.
fn edge(a: [f64; 2], b: [f64; 2]) -> [([f64; 2], f64); 3] {
    let mid = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
    [(a, 1.0), (mid, std::f64::consts::FRAC_1_SQRT_2), (b, 1.0)]
}

/// The block [x0, x1] × [0, H] × [0, H]: u = x (linear), v = y (the rational edge
/// parametrization), w = z.
fn block(x0: f64, x1: f64) -> NurbsVolume {
    let lin = KnotVector::uniform(1, 1);
    let quad = KnotVector::uniform(2, 1);
    let side = edge([0.0, 0.0], [0.0, H]);
    let mut pts = Vec::with_capacity(12);
    let mut ws = Vec::with_capacity(12);
    for z in [0.0, H] {
        for (p, w) in side {
            for x in [x0, x1] {
                pts.push([x, p[1], z]);
                ws.push(w);
            }
        }
    }
    NurbsVolume::new([lin.clone(), quad, lin], pts, ws).expect("valid block")
}

/// The quadratic multipatch mesh at resolution `res`. Patches 0–3: rings (u radial from the
/// cylinder, v counter-clockwise, w = z) facing +x, +y, −x, −y; 4: upstream block; 5:
/// downstream block. Boundaries `inlet`, `outlet`, `cylinder`, `walls`.
///
/// # Errors
/// Knot insertion or interface mismatch (not expected for valid counts).
pub fn mesh(res: Resolution) -> Result<Multipatch, FluidError> {
    let [cx, cy] = CENTRE;
    let (xa, xb) = (0.3, 0.7);
    let outer = [
        edge([xb, 0.0], [xb, H]),
        edge([xb, H], [xa, H]),
        edge([xa, H], [xa, 0.0]),
        edge([xa, 0.0], [xb, 0.0]),
    ];
    let mut patches = Vec::with_capacity(6);
    for (k, out) in outer.into_iter().enumerate() {
        let a0 = -std::f64::consts::FRAC_PI_4 + k as f64 * std::f64::consts::FRAC_PI_2;
        let inner = arc(D / 2.0, a0).map(|(p, w)| ([p[0] + cx, p[1] + cy], w));
        patches.push(ring_patch(inner, out, H));
    }
    patches.push(block(0.0, xa));
    patches.push(block(xb, LENGTH));
    // Refinement: quadratic everywhere, then the knots of each direction.
    let z = graded(res.span, 0.0);
    let around = graded(res.around, 0.0);
    let plan = |p: usize| -> [Vec<f64>; 3] {
        match p {
            0..=3 => [graded(res.radial, BETA_RADIAL), around.clone(), z.clone()],
            4 => [graded(res.upstream, 0.0), around.clone(), z.clone()],
            _ => [
                graded(res.downstream, BETA_DOWNSTREAM),
                around.clone(),
                z.clone(),
            ],
        }
    };
    let mut refined = Vec::with_capacity(6);
    for (p, mut v) in patches.into_iter().enumerate() {
        for (d, knots) in plan(p).into_iter().enumerate() {
            while v.knots()[d].degree() < 2 {
                v = v.elevate_degree(d);
            }
            for t in knots {
                v = v.insert_knot(d, t)?;
            }
        }
        refined.push(v);
    }
    let mut interfaces: Vec<Interface> = (0..4)
        .map(|k| Interface {
            a: pf(k, 1, true),
            b: pf((k + 1) % 4, 1, false),
        })
        .collect();
    interfaces.push(Interface {
        a: pf(2, 0, true),
        b: pf(4, 0, true),
    });
    interfaces.push(Interface {
        a: pf(0, 0, true),
        b: pf(5, 0, false),
    });
    let mut walls: Vec<PatchFace> = vec![pf(1, 0, true), pf(3, 0, true)];
    for b in [4, 5] {
        walls.push(pf(b, 1, false));
        walls.push(pf(b, 1, true));
    }
    for p in 0..6 {
        walls.push(pf(p, 2, false));
        walls.push(pf(p, 2, true));
    }
    let mut bnd = BTreeMap::new();
    bnd.insert("inlet".to_string(), vec![pf(4, 0, false)]);
    bnd.insert("outlet".to_string(), vec![pf(5, 0, true)]);
    bnd.insert(
        "cylinder".to_string(),
        (0..4).map(|k| pf(k, 0, false)).collect(),
    );
    bnd.insert("walls".to_string(), walls);
    Ok(Multipatch::new(refined, interfaces, bnd, 1e-9)?)
}

/// The inflow u = 16 U_m y z (H − y)(H − z)/H⁴ e_x.
pub fn inflow(x: [f64; 3]) -> [f64; 3] {
    let (y, z) = (x[1], x[2]);
    [
        16.0 * U_MAX * y * z * (H - y) * (H - z) / H.powi(4),
        0.0,
        0.0,
    ]
}

/// What a 3D-1Z run measured.
#[derive(Clone, Debug, PartialEq)]
pub struct SchaferTurek {
    /// The resolution.
    pub resolution: Resolution,
    /// Elements.
    pub elements: usize,
    /// Unknowns.
    pub dofs: usize,
    /// Drag coefficient from the consistent (residual) force.
    pub drag: f64,
    /// Lift coefficient from the consistent force.
    pub lift: f64,
    /// Drag coefficient from the traction integrated over the cylinder.
    pub drag_surface: f64,
    /// Lift coefficient from the traction integrated over the cylinder.
    pub lift_surface: f64,
    /// p(0.45, 0.2, 0.205) − p(0.55, 0.2, 0.205).
    pub pressure_drop: f64,
    /// Inflow and outflow rates.
    pub flow: (f64, f64),
    /// Newton iterations.
    pub newton: usize,
    /// Seconds per Newton iteration.
    pub seconds_per_iteration: f64,
}

/// Solves 3D-1Z at resolution `res`.
///
/// # Errors
/// Mesh and solver failures; a pressure point outside the mesh.
pub fn run(res: Resolution, params: &NewtonParams) -> Result<SchaferTurek, FluidError> {
    let mesh = mesh(res)?;
    let mut s = FluidSolver::new(mesh, FLUID, Stabilization::default())?;
    s.set_velocity(&["inlet"], inflow)?;
    s.set_velocity(&["walls", "cylinder"], |_| [0.0; 3])?;
    s.add_traction("outlet", 0.0, 0.5)?;
    let info = s.solve_steady(params)?;
    let scale = 2.0 / (FLUID.density * (4.0 * U_MAX / 9.0).powi(2) * D * H);
    let f = s.boundary_force("cylinder")?;
    let fs = s.surface_force("cylinder")?;
    // The front and back points of the cylinder at mid-span: u = 0, v = 1/2 (the middle of
    // the symmetric rational arc), w = 1/2 of the rings facing −x and +x.
    let pressure = |patch: usize| {
        s.probe_parametric(patch, [0.0, 0.5, 0.5])
            .map(|(_, p)| p)
            .ok_or_else(|| FluidError::parameter("probe", "cylinder point outside the mesh"))
    };
    let (front, back) = (pressure(2)?, pressure(0)?);
    let flow = (-s.flow_rate("inlet")?, s.flow_rate("outlet")?);
    Ok(SchaferTurek {
        resolution: res,
        elements: s.num_elements(),
        dofs: s.num_dofs(),
        drag: scale * f[0],
        lift: scale * f[1],
        drag_surface: scale * fs[0],
        lift_surface: scale * fs[1],
        pressure_drop: front - back,
        flow,
        newton: info.iterations,
        seconds_per_iteration: (info.assembly_seconds + info.solve_seconds)
            / info.iterations.max(1) as f64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mesh_has_an_exact_circle_and_carries_the_inflow_flux() {
        let m = mesh(Resolution::level(0)).unwrap();
        // Cylinder points at radius D/2 from the centre.
        for f in m.boundary("cylinder").unwrap() {
            let p = &m.patches()[f.patch];
            let mut e = p.workspace();
            for k in 0..50 {
                let t = (k as f64 + 0.5) / 50.0;
                let (x, _) = p.eval([0.0, t, (t * 7.0).fract()], &mut e);
                let r = (x[0] - CENTRE[0]).hypot(x[1] - CENTRE[1]);
                assert!((r - D / 2.0).abs() < 1e-13, "r = {r}");
            }
        }
        let mut s = FluidSolver::new(m, FLUID, Stabilization::default()).unwrap();
        // The inflow profile's flux: ∫∫ 16 U_m yz(H−y)(H−z)/H⁴ = 16 U_m H²/36 = 4U_m H²/9.
        s.set_velocity(&["inlet"], inflow).unwrap();
        s.set_velocity(&["walls", "cylinder"], |_| [0.0; 3])
            .unwrap();
        // A state holding the data: the volume projection of the profile with the boundary
        // data imposed on it.
        s.set_initial(inflow, |_| [0.0; 3]).unwrap();
        let q = -s.flow_rate("inlet").unwrap();
        let exact = 4.0 * U_MAX * H * H / 9.0;
        assert!((q / exact - 1.0).abs() < 1e-3, "{q} vs {exact}");
        // A probe inside the box around the cylinder and one inside the cylinder.
        assert!(s.probe([0.6, 0.3, 0.1]).is_some());
        assert!(s.probe([0.5, 0.2, 0.1]).is_none());
        // The pressure points are the cylinder's front and back at mid-span.
        for (patch, x) in [(2, 0.45), (0, 0.55)] {
            let p = &s.mesh().patches()[patch];
            let (y, _) = p.eval([0.0, 0.5, 0.5], &mut p.workspace());
            let want = [x, CENTRE[1], H / 2.0];
            assert!((0..3).all(|d| (y[d] - want[d]).abs() < 1e-14), "{y:?}");
        }
    }
}
