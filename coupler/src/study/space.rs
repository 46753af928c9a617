//! The design space of a study: the leaflet parameters (x1, x2, x3) in cm (paper §2.1.3: the
//! free edge's p_f = p_c + x1 t_p + x2 n_p, the belly's p_b = p_o + x3 n_p), as a grid
//! (every combination of three lists, x3 fastest) or an explicit list of points, and which
//! of them the geometry can build.
//!
//! ```toml
//! [space]
//! x1 = [0.05, 0.25, 0.45]          # a grid: 3 × 3 × 4 = 36 designs (the paper's)
//! x2 = [0.1, 0.3, 0.5]
//! x3 = [0.5, 0.8, 1.1, 1.4]
//! # points = [[0.05, 0.1, 0.8], [0.25, 0.3, 1.1]]   # or a list
//! ```

use serde::{Deserialize, Serialize};

/// `[space]`.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SpaceSpec {
    /// Grid values of x1 (cm).
    pub x1: Option<Vec<f64>>,
    /// Grid values of x2 (cm).
    pub x2: Option<Vec<f64>>,
    /// Grid values of x3 (cm).
    pub x3: Option<Vec<f64>>,
    /// Explicit designs (x1, x2, x3), cm.
    pub points: Option<Vec<[f64; 3]>>,
}

/// One design of a study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DesignPoint {
    /// Its index in the study (the order of [`SpaceSpec::points`] or of the grid).
    pub id: usize,
    /// (x1, x2, x3), cm.
    pub x: [f64; 3],
}

impl DesignPoint {
    /// The directory name of its runs: `design-NNN`.
    pub fn dir_name(&self) -> String {
        format!("design-{:03}", self.id)
    }
}

impl SpaceSpec {
    /// The designs, in order: the list as given, or the grid with x3 fastest, then x2, x1.
    ///
    /// # Errors
    /// The entry at fault (`space.x2`, `space.points[3]`): a grid and a list together, a grid
    /// without one of its lists, an empty list, a value that is not finite, a design repeated.
    pub fn designs(&self) -> Result<Vec<DesignPoint>, (String, String)> {
        let grid = [&self.x1, &self.x2, &self.x3];
        let xs: Vec<[f64; 3]> = match (&self.points, grid.iter().any(|g| g.is_some())) {
            (Some(_), true) => {
                return Err((
                    "space".into(),
                    "give either the grid (x1, x2, x3) or `points`, not both".into(),
                ));
            }
            (None, false) => {
                return Err((
                    "space".into(),
                    "no designs: give the grid (x1, x2, x3) or `points`".into(),
                ));
            }
            (Some(p), false) => {
                if p.is_empty() {
                    return Err(("space.points".into(), "is empty".into()));
                }
                for (i, x) in p.iter().enumerate() {
                    if let Some(v) = x.iter().find(|v| !v.is_finite()) {
                        return Err((format!("space.points[{i}]"), format!("{v} is not finite")));
                    }
                }
                p.clone()
            }
            (None, true) => {
                let mut lists: Vec<&Vec<f64>> = Vec::new();
                for (k, g) in grid.iter().enumerate() {
                    let name = format!("space.x{}", k + 1);
                    let Some(g) = g else {
                        return Err((name, "missing: a grid needs x1, x2 and x3".into()));
                    };
                    if g.is_empty() {
                        return Err((name, "is empty".into()));
                    }
                    if let Some(v) = g.iter().find(|v| !v.is_finite()) {
                        return Err((name, format!("{v} is not finite")));
                    }
                    lists.push(g);
                }
                let mut out = Vec::new();
                for &a in lists[0] {
                    for &b in lists[1] {
                        for &c in lists[2] {
                            out.push([a, b, c]);
                        }
                    }
                }
                out
            }
        };
        for i in 0..xs.len() {
            if let Some(j) = (0..i).find(|&j| xs[j] == xs[i]) {
                return Err((
                    "space".into(),
                    format!("design {:?} is given twice (designs {j} and {i})", xs[i]),
                ));
            }
        }
        Ok(xs
            .into_iter()
            .enumerate()
            .map(|(id, x)| DesignPoint { id, x })
            .collect())
    }
}

/// Whether the geometry builds design `x` on the root and leaflet resolution of `design`
/// (its leaflets alone, without the volumes: fast): `Err` holds the geometry's reason (a
/// leaflet leaving the lumen, or crossing into a neighbour's sector, …).
///
/// # Errors
/// The reason the design is inadmissible.
pub fn admissible(
    design: &geometry::design::DesignCase,
    x: [f64; 3],
    dir: &std::path::Path,
) -> Result<geometry::design::DesignOutput, String> {
    let mut d = design.clone();
    [d.x1, d.x2, d.x3] = x;
    d.volumes = false;
    geometry::design::build_in(&d, dir).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_papers_grid_is_36_designs_x3_fastest() {
        let s = SpaceSpec {
            x1: Some(vec![0.05, 0.25, 0.45]),
            x2: Some(vec![0.1, 0.3, 0.5]),
            x3: Some(vec![0.5, 0.8, 1.1, 1.4]),
            points: None,
        };
        let d = s.designs().unwrap();
        assert_eq!(d.len(), 36);
        assert_eq!(d[0].x, [0.05, 0.1, 0.5]);
        assert_eq!(d[1].x, [0.05, 0.1, 0.8]);
        assert_eq!(d[4].x, [0.05, 0.3, 0.5]);
        assert_eq!(d[35].x, [0.45, 0.5, 1.4]);
        assert_eq!(d[35].id, 35);
        assert_eq!(d[7].dir_name(), "design-007");
    }

    #[test]
    fn bad_spaces_are_refused_naming_the_entry() {
        let grid = SpaceSpec {
            x1: Some(vec![0.05]),
            x2: Some(vec![0.1]),
            x3: None,
            points: None,
        };
        assert_eq!(grid.designs().unwrap_err().0, "space.x3");
        let both = SpaceSpec {
            points: Some(vec![[0.05, 0.1, 0.8]]),
            ..grid.clone()
        };
        assert!(both.designs().unwrap_err().1.contains("not both"));
        let nan = SpaceSpec {
            points: Some(vec![[0.05, 0.1, 0.8], [0.05, f64::NAN, 0.8]]),
            ..SpaceSpec::default()
        };
        assert_eq!(nan.designs().unwrap_err().0, "space.points[1]");
        let twice = SpaceSpec {
            points: Some(vec![[0.05, 0.1, 0.8], [0.25, 0.1, 0.8], [0.05, 0.1, 0.8]]),
            ..SpaceSpec::default()
        };
        assert!(twice.designs().unwrap_err().1.contains("designs 0 and 2"));
        assert!(SpaceSpec::default().designs().is_err());
    }

    /// x* builds; a free edge pushed out through the wall (x1 = 4 cm) does not, and the
    /// reason names the parameters and what is wrong.
    #[test]
    fn the_geometry_says_which_designs_it_can_build() {
        let dir = std::env::temp_dir();
        let coarse = geometry::design::DesignCase {
            leaflet_elements: [6, 8],
            ..Default::default()
        };
        let built = admissible(&coarse, [0.05, 0.1, 0.8], &dir).unwrap();
        assert_eq!(built.metrics.len(), 3);
        assert!(built.volumes.is_none());
        let e = admissible(&coarse, [4.0, 0.1, 0.8], &dir).unwrap_err();
        assert!(
            e.contains("design.x1/x2/x3") && e.contains("leaves the lumen"),
            "{e}"
        );
    }
}
