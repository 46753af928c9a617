//! The shell's rungs of the verification ladder (`shell-proc verify`, run by `valsalva verify
//! shell-*`), each against a published or closed-form reference
//! (`shared/reference/benchmarks.md`). Every check has a quick version (the tests) and a full
//! one.
//!
//! | check | asserts |
//! |---|---|
//! | `scordelis-lo` | roof under self-weight: free-edge midpoint deflection 0.3006 within 1 %, table over 4 meshes |
//! | `pinched-cylinder` | radial displacement under the load 1.8248e-5 within 2 % |
//! | `hemisphere` | radial displacement at a load point 0.0924 within 2 % |
//! | `cantilever-shear` | Sze et al. 2004 tip displacements at P/P_max = 0.2, 0.6, 1 within 1 % |
//!
//! Geometry: quarter/eighth models with the symmetry constraints of [`crate::shell`] on exact
//! rational quadratic arcs, degree-elevated and refined uniformly.

use std::collections::BTreeMap;
use std::f64::consts::PI;

use iga::curve::NurbsCurve;
use iga::knots::KnotVector;
use iga::multipatch::Face;
use iga::surface::NurbsSurface;

pub use protocol::verify::Check;

use crate::ShellError;
use crate::kinematics::Section;
use crate::material::Material;
use crate::shell::{Constraint, EdgeLoad, Loads, NewtonParams, Patch, PointLoad, Shell};

/// Names of the checks, in ladder order.
pub const CHECKS: &[&str] = &[
    "scordelis-lo",
    "pinched-cylinder",
    "hemisphere",
    "cantilever-shear",
];

/// Runs the check `name`.
///
/// # Errors
/// An unknown name; solver failures.
pub fn run(name: &str, quick: bool) -> Result<Vec<Check>, ShellError> {
    match name {
        "scordelis-lo" => scordelis_lo(quick),
        "pinched-cylinder" => pinched_cylinder(quick),
        "hemisphere" => hemisphere(quick),
        "cantilever-shear" => cantilever_shear(quick),
        _ => Err(ShellError::param(
            "check",
            format!("unknown check `{name}` (known: {})", CHECKS.join(", ")),
        )),
    }
}

/// `shell-proc verify [CHECK…] [--quick] [--json]`.
pub fn main(args: &[String]) -> std::process::ExitCode {
    protocol::verify::main("shell-proc", args, CHECKS, run)
}

/// The exact quadratic arc of radius `r` from angle 0 to `phi` (< π), as (cos, sin) × r.
pub fn arc(r: f64, phi: f64) -> NurbsCurve<2> {
    let h = (0.5 * phi).cos();
    let m = r / h;
    NurbsCurve::new(
        KnotVector::new(2, vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0]).expect("valid"),
        vec![
            [r, 0.0],
            [m * (0.5 * phi).cos(), m * (0.5 * phi).sin()],
            [r * phi.cos(), r * phi.sin()],
        ],
        vec![1.0, h, 1.0],
    )
    .expect("valid")
}

/// A straight segment 0 → `l`.
fn segment(l: f64) -> NurbsCurve<1> {
    NurbsCurve::new(KnotVector::uniform(1, 1), vec![[0.0], [l]], vec![1.0, 1.0]).expect("valid")
}

/// Elevates `s` to `degree` in both directions and splits it into `n` × `m` elements.
pub fn refine(mut s: NurbsSurface<3>, degree: usize, n: usize, m: usize) -> NurbsSurface<3> {
    for d in 0..2 {
        let have = if d == 0 {
            s.knot_vectors().0.degree()
        } else {
            s.knot_vectors().1.degree()
        };
        for _ in have..degree {
            s = s.elevate_degree(d);
        }
    }
    s.subdivide(0, n).subdivide(1, m)
}

fn patch(name: &str, surface: NurbsSurface<3>) -> Patch {
    Patch {
        name: name.into(),
        surface,
        edges: BTreeMap::new(),
    }
}

fn sym(edge: &str, axis: usize) -> Constraint {
    Constraint::Symmetry {
        patch: "s".into(),
        edge: edge.into(),
        axis,
    }
}

fn fixed(edge: &str, components: &[usize]) -> Constraint {
    Constraint::Fixed {
        patch: "s".into(),
        edge: edge.into(),
        components: components.to_vec(),
    }
}

/// Vertical deflection at the free-edge midpoint of the Scordelis–Lo roof (quarter model,
/// degree `p`, `n` × `n` elements).
///
/// # Errors
/// Solver failures.
pub fn scordelis_lo_deflection(p: usize, n: usize) -> Result<f64, ShellError> {
    let (r, l, phi) = (25.0, 50.0, 40.0f64.to_radians());
    // u along the arc from the crown (x = 0, z = R) to the free edge, v along y.
    let a = arc(r, phi);
    let s = NurbsSurface::tensor(&a, &segment(0.5 * l), |c, y| [c[1], y[0], c[0]]).expect("valid");
    let s = refine(s, p, n, n);
    let mut shell = Shell::new(
        vec![patch("s", s)],
        Section::new(Material::st_venant_kirchhoff(4.32e8, 0.0)?, 0.25, 1),
        1.0,
        0.0,
        &[fixed("v0", &[0, 2]), sym("v1", 1), sym("u0", 0)],
    )?;
    let loads = Loads {
        area_force: [0.0, 0.0, -90.0],
        ..Loads::default()
    };
    let u = shell.solve_linear(&loads)?;
    let (_, d) = shell.point(0, [1.0, 1.0], &u);
    Ok(-d[2])
}

fn scordelis_lo(quick: bool) -> Result<Vec<Check>, ShellError> {
    let meshes: &[usize] = if quick { &[4, 8] } else { &[4, 8, 16, 32] };
    let mut rows = Vec::new();
    for &n in meshes {
        let w = scordelis_lo_deflection(3, n)?;
        rows.push(Check::new(
            "scordelis-lo",
            format!("free-edge midpoint deflection, cubic {n}×{n} (quarter)"),
            w,
            0.3006,
            0.01,
        ));
    }
    Ok(rows)
}

fn pinched_cylinder(quick: bool) -> Result<Vec<Check>, ShellError> {
    let (r, l) = (300.0, 600.0);
    let (p, n) = if quick { (4, 12) } else { (4, 32) };
    let a = arc(r, 0.5 * PI);
    let s = NurbsSurface::tensor(&a, &segment(0.5 * l), |c, z| [c[0], c[1], z[0]]).expect("valid");
    let s = refine(s, p, n, n);
    let mut shell = Shell::new(
        vec![patch("s", s)],
        Section::new(Material::st_venant_kirchhoff(3e6, 0.3)?, 3.0, 1),
        1.0,
        0.0,
        &[
            fixed("v0", &[0, 1]),
            sym("v1", 2),
            sym("u0", 1),
            sym("u1", 0),
        ],
    )?;
    let loads = Loads {
        points: vec![PointLoad {
            patch: 0,
            uv: [1.0, 1.0],
            force: [0.0, -0.25, 0.0],
        }],
        ..Loads::default()
    };
    let u = shell.solve_linear(&loads)?;
    let (_, d) = shell.point(0, [1.0, 1.0], &u);
    Ok(vec![Check::new(
        "pinched-cylinder",
        format!("radial displacement under the load, degree {p} {n}×{n} (1/8)"),
        -d[1],
        1.8248e-5,
        0.02,
    )])
}

fn hemisphere(quick: bool) -> Result<Vec<Check>, ShellError> {
    let r = 10.0;
    let (p, n) = if quick { (3, 12) } else { (4, 24) };
    // u along the meridian from the equator (z = 0) to the pole, v around from the x axis.
    let meridian = arc(r, 0.5 * PI);
    let around = arc(1.0, 0.5 * PI);
    let s = NurbsSurface::tensor(&meridian, &around, |m, c| [m[0] * c[0], m[0] * c[1], m[1]])
        .expect("valid");
    let s = refine(s, p, n, n);
    let mut shell = Shell::new(
        vec![patch("s", s)],
        Section::new(Material::st_venant_kirchhoff(6.825e7, 0.3)?, 0.04, 1),
        1.0,
        0.0,
        &[
            Constraint::Merge {
                patch: "s".into(),
                edge: "u1".into(),
            },
            fixed("u1", &[2]),
            sym("v0", 1),
            sym("v1", 0),
        ],
    )?;
    let loads = Loads {
        points: vec![
            PointLoad {
                patch: 0,
                uv: [0.0, 0.0],
                force: [1.0, 0.0, 0.0],
            },
            PointLoad {
                patch: 0,
                uv: [0.0, 1.0],
                force: [0.0, -1.0, 0.0],
            },
        ],
        ..Loads::default()
    };
    let u = shell.solve_linear(&loads)?;
    let (_, d) = shell.point(0, [0.0, 0.0], &u);
    Ok(vec![Check::new(
        "hemisphere",
        format!("radial displacement at a load point, degree {p} {n}×{n} (quarter)"),
        d[0],
        0.0924,
        0.02,
    )])
}

/// Tip displacements (−u, w) of the Sze et al. cantilever under end shear at the given load
/// fractions (degree `p`, `n` elements along, `m` across).
///
/// # Errors
/// Solver failures.
pub fn cantilever_shear_tip(
    p: usize,
    n: usize,
    m: usize,
    fractions: &[f64],
) -> Result<Vec<(f64, f64)>, ShellError> {
    let (l, b, h, pmax) = (10.0, 1.0, 0.1, 4.0);
    let s =
        NurbsSurface::tensor(&segment(l), &segment(b), |x, y| [x[0], y[0], 0.0]).expect("valid");
    let s = refine(s, p, n, m);
    let mut shell = Shell::new(
        vec![patch("s", s)],
        Section::new(Material::st_venant_kirchhoff(1.2e6, 0.0)?, h, 1),
        1.0,
        0.0,
        &[Constraint::Clamped {
            patch: "s".into(),
            edge: "u0".into(),
        }],
    )?;
    let mut u = vec![0.0; 3 * shell.num_nodes()];
    let mut out = Vec::new();
    let steps = 20;
    let mut done = 0.0;
    for &f in fractions {
        // Load steps of at most 1/steps of P_max.
        let k = (((f - done) * steps as f64).ceil() as usize).max(1);
        for i in 1..=k {
            let lf = done + (f - done) * i as f64 / k as f64;
            let loads = Loads {
                edges: vec![EdgeLoad {
                    patch: 0,
                    edges: vec![Face::new(0, true)],
                    force: [0.0, 0.0, lf * pmax / b],
                }],
                ..Loads::default()
            };
            shell.solve_static(&mut u, &loads, &NewtonParams::default())?;
        }
        done = f;
        let (_, d) = shell.point(0, [1.0, 0.5], &u);
        out.push((-d[0], d[2]));
    }
    Ok(out)
}

fn cantilever_shear(quick: bool) -> Result<Vec<Check>, ShellError> {
    let (n, tol) = if quick { (8, 0.01) } else { (16, 0.01) };
    let table = [
        (0.2, 0.381, 2.493),
        (0.6, 2.002, 5.444),
        (1.0, 3.286, 6.698),
    ];
    let tips = cantilever_shear_tip(3, n, 1, &table.map(|t| t.0))?;
    let mut rows = Vec::new();
    for ((f, mu, w), (cu, cw)) in table.iter().zip(tips) {
        rows.push(Check::new(
            "cantilever-shear",
            format!("−u_tip at P/P_max = {f}, cubic {n}×1"),
            cu,
            *mu,
            tol,
        ));
        rows.push(Check::new(
            "cantilever-shear",
            format!("w_tip at P/P_max = {f}, cubic {n}×1"),
            cw,
            *w,
            tol,
        ));
    }
    Ok(rows)
}
