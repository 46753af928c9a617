//! Prestress S₀ by the fixed-point procedure of paper eq. 6–7 (Hsu & Bazilevs 2011).
//!
//! The imaged (peak-systolic) configuration is loaded, so it cannot be stress-free. We seek S₀
//! with (eq. 6)
//! ```text
//! ∫_Ω₀ ∇_X w : S₀ dΩ + ∫_Γ₀ w·h̃_f dΓ = 0   for all w,
//! ```
//! a particular solution found by iterating, from S₀⁰ = 0:
//! 1. y = 0 (F = I, S = 0);
//! 2. solve the loaded problem (eq. 7) for y with S₀ = S₀ᵏ;
//! 3. S₀ᵏ⁺¹ = S(y) + S₀ᵏ,
//!
//! until max |y| falls below `tolerance` × max |y| of the first iteration (the unprestressed
//! displacement). Step 2 is solved statically here (eq. 7 without its inertia term, i.e. the
//! limit of a large pseudo time step), so the constraints must remove the rigid modes. On
//! failure the last S₀ stays in the wall and the error carries the history.
//!
//! S₀ is stored per quadrature point in HDF5 (`/prestress`, n_points × 6, Voigt order 11, 22,
//! 33, 12, 23, 13, dyn/cm²) with the element and point counts as attributes, and read back by
//! later runs on the same mesh.

use std::path::Path;

use crate::ArteryError;
use crate::material::Sym;
use crate::wall::{Loads, NewtonParams, Wall};
use iga::newton::{LoadPath, LoadPathParams, NewtonInfo};

/// Parameters of the fixed point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PrestressParams {
    /// Stop when max |y| ≤ tolerance × max |y| of the first iteration.
    pub tolerance: f64,
    /// Iterations allowed.
    pub max_iterations: usize,
    /// Newton parameters of each solve.
    pub newton: NewtonParams,
}

impl Default for PrestressParams {
    fn default() -> Self {
        Self {
            tolerance: 1e-4,
            max_iterations: 40,
            newton: NewtonParams::default(),
        }
    }
}

/// What the fixed point did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PrestressInfo {
    /// max |y| (cm) per iteration.
    pub history: Vec<f64>,
    /// Newton iterations per fixed-point iteration.
    pub newton_iterations: Vec<usize>,
    /// Wall time, s.
    pub seconds: f64,
}

/// Computes S₀ for `loads` into `wall` (starting from its current S₀, normally zero).
///
/// # Errors
/// [`ArteryError::Prestress`] with the history if it does not converge (the last S₀ is kept);
/// Newton and element errors of the solves.
pub fn compute_prestress(
    wall: &mut Wall,
    loads: &Loads,
    params: &PrestressParams,
) -> Result<PrestressInfo, ArteryError> {
    let t0 = std::time::Instant::now();
    let mut info = PrestressInfo::default();
    let n = wall.num_dofs();
    let mut first = None;
    // Each solve tries the whole load at once and, when Newton fails (an iterate that inverts
    // an element, no convergence), follows the load path from y = 0 in halved increments.
    let path = LoadPath {
        params: LoadPathParams {
            first: 1.0,
            max: 1.0,
            min: 1.0 / 64.0,
            easy: 4,
        },
    };
    for k in 0..params.max_iterations {
        let mut y = vec![0.0; n];
        let mut newton = 0;
        path.run(
            &mut y,
            |f, y| {
                let r = wall.solve_static(y, &scaled(loads, f), &params.newton)?;
                newton += r.residuals.len();
                Ok::<_, ArteryError>(NewtonInfo {
                    iterations: r.residuals.len().saturating_sub(1),
                    ..NewtonInfo::default()
                })
            },
            |_, _| {},
        )
        .map_err(|(e, factor)| ArteryError::PrestressSolve {
            iteration: k + 1,
            factor,
            history: info.history.clone(),
            source: Box::new(e),
        })?;
        info.newton_iterations.push(newton);
        let max = y
            .chunks(3)
            .map(|c| (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt())
            .fold(0.0, f64::max);
        info.history.push(max);
        let first = *first.get_or_insert(max);
        let s = wall.stress_at_points(&y)?;
        let mut s0 = wall.prestress().to_vec();
        for (a, b) in s0.iter_mut().zip(&s) {
            for k in 0..6 {
                a[k] += b[k];
            }
        }
        if max <= params.tolerance * first || max == 0.0 {
            // y ≈ 0: S(y) is the last correction; keep it.
            wall.set_prestress(s0)?;
            info.seconds = t0.elapsed().as_secs_f64();
            return Ok(info);
        }
        wall.set_prestress(s0)?;
    }
    Err(ArteryError::Prestress {
        iterations: params.max_iterations,
        history: info.history,
    })
}

/// `loads` times `f`.
fn scaled(loads: &Loads, f: f64) -> Loads {
    Loads {
        pressure: loads
            .pressure
            .iter()
            .map(|(n, p)| (n.clone(), f * p))
            .collect(),
        nodal: loads
            .nodal
            .as_ref()
            .map(|v| v.iter().map(|x| f * x).collect()),
        body: loads.body.map(|b| f * b),
    }
}

/// Writes S₀ to `path` (HDF5, dataset `/prestress`).
///
/// # Errors
/// [`ArteryError::File`].
pub fn write_prestress(path: &Path, s0: &[Sym], num_elements: usize) -> Result<(), ArteryError> {
    let err = |e: hdf5::Error| ArteryError::File {
        path: path.display().to_string(),
        detail: e.to_string(),
    };
    let tmp = path.with_extension("h5.tmp");
    {
        let f = hdf5::File::create(&tmp).map_err(err)?;
        let flat: Vec<f64> = s0.iter().flatten().copied().collect();
        let ds = f
            .new_dataset::<f64>()
            .shape((s0.len(), 6))
            .create("prestress")
            .map_err(err)?;
        ds.write_raw(&flat).map_err(err)?;
        ds.new_attr::<u64>()
            .create("num_elements")
            .and_then(|a| a.write_scalar(&(num_elements as u64)))
            .map_err(err)?;
        ds.new_attr::<hdf5::types::VarLenUnicode>()
            .create("layout")
            .and_then(|a| {
                a.write_scalar(
                    &"quadrature points x Voigt (11, 22, 33, 12, 23, 13), dyn/cm^2"
                        .parse::<hdf5::types::VarLenUnicode>()
                        .expect("ascii"),
                )
            })
            .map_err(err)?;
    }
    std::fs::rename(&tmp, path).map_err(|e| ArteryError::File {
        path: path.display().to_string(),
        detail: e.to_string(),
    })
}

/// Reads S₀ written by [`write_prestress`], checking it fits a wall of `num_points` quadrature
/// points and `num_elements` elements.
///
/// # Errors
/// [`ArteryError::File`] for an unreadable file or one of another mesh.
pub fn read_prestress(
    path: &Path,
    num_points: usize,
    num_elements: usize,
) -> Result<Vec<Sym>, ArteryError> {
    let fail = |detail: String| ArteryError::File {
        path: path.display().to_string(),
        detail,
    };
    let f = hdf5::File::open(path).map_err(|e| fail(e.to_string()))?;
    let ds = f
        .dataset("prestress")
        .map_err(|e| fail(format!("no dataset `prestress`: {e}")))?;
    let ne: u64 = ds
        .attr("num_elements")
        .and_then(|a| a.read_scalar())
        .map_err(|e| fail(e.to_string()))?;
    let shape = ds.shape();
    if shape != [num_points, 6] || ne as usize != num_elements {
        return Err(fail(format!(
            "prestress of shape {shape:?} on {ne} elements; this wall has {num_points} points × 6 on {num_elements} elements"
        )));
    }
    let flat: Vec<f64> = ds.read_raw().map_err(|e| fail(e.to_string()))?;
    Ok(flat
        .chunks(6)
        .map(|c| [c[0], c[1], c[2], c[3], c[4], c[5]])
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prestress_file_round_trips_and_refuses_another_mesh() {
        let dir = std::env::temp_dir().join(format!("vs-prestress-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s0.h5");
        let s0: Vec<Sym> = (0..54)
            .map(|q| std::array::from_fn(|k| (q * 6 + k) as f64 * 1.25e3 - 7.0))
            .collect();
        write_prestress(&path, &s0, 2).unwrap();
        assert_eq!(read_prestress(&path, 54, 2).unwrap(), s0);
        let err = read_prestress(&path, 81, 3).unwrap_err().to_string();
        assert!(err.contains("this wall has 81 points"), "{err}");
        let err = read_prestress(&dir.join("none.h5"), 54, 2)
            .unwrap_err()
            .to_string();
        assert!(err.contains("none.h5"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
