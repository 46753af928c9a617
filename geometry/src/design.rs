//! `valsalva design`: a design case (the root's dimensions, the leaflet parameters x₁, x₂, x₃,
//! resolutions, the wall thickness) → the surfaces of the design, checked, and the files users
//! and solvers read.
//!
//! A case file holds a `[design]` table; every field is optional and defaults to the paper's
//! design x* = (0.05, 0.1, 0.8) cm on the default root ([`RootParams`]):
//! ```toml
//! [design]
//! x1 = 0.05               # cm, free-edge centre p_f along t_p
//! x2 = 0.1                # cm, p_f along n_p
//! x3 = 0.8                # cm, belly point p_b along n_p
//! lumen_elements = [36, 30]     # around, along
//! leaflet_elements = [21, 29]   # the paper's 609 cubic elements per leaflet
//! wall_thickness = 0.25   # cm
//! volumes = true          # build the lumen and wall volumes (false: surfaces only, for studies)
//! [design.root]           # RootParams, e.g.
//! annulus_diameter = 2.6  # cm
//! [design.volume]         # VolumeParams: the paper's resolution by default, e.g.
//! around = 12             # elements per quarter turn
//! [design.image]          # an image-based root instead of the default one (FitParams)
//! file = "root.stl"       # or .vtk / .vtp; relative to the case file
//! units = "mm"
//! ```
//! With `[design.image]` the lumen surface is the least-squares fit of the STL or VTK PolyData
//! surface ([`crate::fit`],
//! `lumen_elements` elements); the key points sit on it at `[design.root]`'s commissure azimuths
//! and heights (z = 0 at the annulus, `inlet_length` above the inlet rim), and the leaflets are
//! checked against it.
//! [`write`] puts into the output directory:
//! - `geometry.json`: the volumes `lumen` (the fluid's mesh; boundaries `inlet`, `outlet`,
//!   `lumen`) and `wall` (the artery's; `inner`, `outer`, `inlet`, `outlet`), and the surfaces
//!   `lumen`, `wall_outer`, `leaflet_1..3` and `leaflet_1..3_extended` (each leaflet with its
//!   fictitious extension into the wall: the leaflet is its parameter square [0, 1]², between
//!   double knots), in the geometry-file format of `iga::io` (the one
//!   source of geometry for the solvers: a fluid case reads `mesh.file = "geometry.json"`);
//! - `leaflets.stl` (cm), `design.igs` (IGES 5.3, entity 128), `design.xdmf` + `design.h5`
//!   (the surfaces), `lumen.xdmf`/`.h5` and `wall.xdmf`/`.h5` (the volumes, one hexahedron an
//!   element, for ParaView);
//! - `design.png`: a picture of the root, the leaflets, their curves and the key points
//!   ([`crate::picture`]);
//! - `metrics.json`: the design, the key points, each leaflet's [`LeafletMetrics`] and the
//!   volumes' [`VolumeStats`] (element counts, minimum scaled Jacobian, volume check).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use iga::io::{GeometryFile, SurfaceSpec, VolumeSpec};
use iga::surface::NurbsSurface;
use serde::{Deserialize, Serialize};

use crate::GeometryError;
use crate::fit::{Fit, FitParams};
use crate::leaflets::{Design, LeafletCurves, extended_leaflet, leaflet_surface};
use crate::metrics::{LeafletMetrics, leaflet_metrics};
use crate::root::{KeyPoints, Root, RootParams};
use crate::volume::{VolumeParams, VolumeStats, Volumes};
use crate::wall::offset_surface;

/// The `[design]` table of a case.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct DesignCase {
    /// The root's dimensions.
    pub root: RootParams,
    /// x₁ (cm).
    pub x1: f64,
    /// x₂ (cm).
    pub x2: f64,
    /// x₃ (cm).
    pub x3: f64,
    /// Lumen surface elements (around, along).
    pub lumen_elements: [usize; 2],
    /// Elements per leaflet (across, along).
    pub leaflet_elements: [usize; 2],
    /// Wall thickness (cm).
    pub wall_thickness: f64,
    /// Depth (cm) of the leaflets' fictitious extension into the wall (less than the wall).
    pub leaflet_extension: f64,
    /// Build the lumen and wall volumes.
    pub volumes: bool,
    /// Their resolution and construction.
    pub volume: VolumeParams,
    /// An image-based root (an STL to fit) instead of the default one.
    pub image: Option<FitParams>,
}

impl Default for DesignCase {
    fn default() -> Self {
        Self {
            root: RootParams::default(),
            x1: Design::PAPER.x1,
            x2: Design::PAPER.x2,
            x3: Design::PAPER.x3,
            lumen_elements: [36, 30],
            leaflet_elements: [21, 29],
            wall_thickness: 0.25,
            leaflet_extension: 0.125,
            volumes: true,
            volume: VolumeParams::default(),
            image: None,
        }
    }
}

#[derive(Deserialize)]
struct CaseFile {
    #[serde(default)]
    design: DesignCase,
}

impl DesignCase {
    /// The `[design]` table of the TOML text `text` (other tables are ignored; a missing
    /// table is the default design).
    ///
    /// # Errors
    /// [`GeometryError::Parameter`] naming the field that does not parse.
    pub fn parse(text: &str) -> Result<Self, GeometryError> {
        let f: CaseFile = toml::from_str(text)
            .map_err(|e| GeometryError::param("design", e.message().to_string()))?;
        Ok(f.design)
    }

    fn design(&self) -> Design {
        Design {
            x1: self.x1,
            x2: self.x2,
            x3: self.x3,
        }
    }
}

/// A built design.
#[derive(Clone, Debug)]
pub struct DesignOutput {
    /// The case it came from.
    pub case: DesignCase,
    /// The analytic root.
    pub root: Root,
    /// The lumen surface.
    pub lumen: NurbsSurface<3>,
    /// The wall's outer surface.
    pub wall: NurbsSurface<3>,
    /// The key points.
    pub keys: KeyPoints,
    /// Each leaflet's curves and surface.
    pub leaflets: Vec<(LeafletCurves, NurbsSurface<3>)>,
    /// Each leaflet's fictitious extension into the wall ([`extended_leaflet`]).
    pub extensions: Vec<NurbsSurface<3>>,
    /// Each leaflet's metrics.
    pub metrics: Vec<LeafletMetrics>,
    /// The lumen and wall volumes (unless the case turned them off).
    pub volumes: Option<Volumes>,
    /// The fit of an image-based root.
    pub fit: Option<Fit>,
}

/// How far (cm) a leaflet point may lie outside the analytic root: the interpolation error of
/// the attachment edge at the default resolutions.
pub const LUMEN_TOLERANCE: f64 = 5e-3;

/// Builds and checks the design of `case` (files relative to the working directory).
///
/// # Errors
/// As [`build_in`].
pub fn build(case: &DesignCase) -> Result<DesignOutput, GeometryError> {
    build_in(case, Path::new("."))
}

/// Builds and checks the design of `case`, its files relative to `dir`.
///
/// # Errors
/// [`GeometryError::Parameter`] naming the field at fault: root dimensions, resolutions, the
/// wall thickness, the image (`design.image.*`: a bad STL, its units), or the design point
/// (`design.x1/x2/x3`) when a leaflet leaves the lumen or its sector between its commissures
/// (where it would meet a neighbour).
pub fn build_in(case: &DesignCase, dir: &Path) -> Result<DesignOutput, GeometryError> {
    // Every field named as the case spells it.
    let root = Root::new(case.root.clone()).map_err(|e| match e {
        GeometryError::Parameter { field, detail } => GeometryError::Parameter {
            field: format!("design.root.{field}"),
            detail,
        },
        e => e,
    })?;
    let [around, along] = case.lumen_elements;
    let (lumen, fit) = match &case.image {
        None => (
            root.lumen_surface(around, along)
                .map_err(|e| rename(e, "lumen elements", "design.lumen_elements"))?,
            None,
        ),
        Some(img) => {
            let Some(file) = &img.file else {
                return Err(GeometryError::param(
                    "design.image.file",
                    "the STL to fit is missing".into(),
                ));
            };
            let f = crate::fit::fit_file(&dir.join(file), case.lumen_elements, img).map_err(
                |e| match e {
                    GeometryError::Parameter { field, detail } if field.starts_with("image") => {
                        GeometryError::Parameter {
                            field: format!("design.{field}"),
                            detail,
                        }
                    }
                    e => e,
                },
            )?;
            (f.surface.clone(), Some(f))
        }
    };
    let keys = root.key_points(&lumen);
    let [nu, nv] = case.leaflet_elements;
    let mut leaflets = Vec::new();
    for k in 0..3 {
        let (c, s) = leaflet_surface(&lumen, &keys, k, &case.design(), nu, nv)
            .map_err(|e| rename(e, "leaflet elements", "design.leaflet_elements"))?;
        match fit {
            None => check_leaflet(&root, &|t, z| root.radius(t, z), &s, k)?,
            Some(_) => check_leaflet(&root, &|t, z| surface_radius(&lumen, t, z), &s, k)?,
        }
        leaflets.push((c, s));
    }
    let wall = offset_surface(&lumen, case.wall_thickness)
        .map_err(|e| rename(e, "wall.thickness", "design.wall_thickness"))?;
    let metrics = leaflets
        .iter()
        .map(|(c, s)| leaflet_metrics(c, s))
        .collect();
    if case.leaflet_extension >= case.wall_thickness {
        return Err(GeometryError::param(
            "design.leaflet_extension",
            format!(
                "{} cm must be less than the wall thickness {} cm (the extension stays in the wall)",
                case.leaflet_extension, case.wall_thickness
            ),
        ));
    }
    let extensions = leaflets
        .iter()
        .map(|(_, s)| extended_leaflet(s, &lumen, case.leaflet_extension))
        .collect::<Result<Vec<_>, _>>()?;
    let volumes = if case.volumes {
        let v = crate::volume::build(
            &lumen,
            (0.0, root.sinus_height()),
            case.wall_thickness,
            &case.volume,
        )
        .map_err(|e| match e {
            GeometryError::Parameter { field, detail } if field.starts_with("volume.") => {
                GeometryError::Parameter {
                    field: format!("design.{field}"),
                    detail,
                }
            }
            e => rename(e, "wall.thickness", "design.wall_thickness"),
        })?;
        Some(v)
    } else {
        None
    };
    Ok(DesignOutput {
        case: case.clone(),
        root,
        lumen,
        wall,
        keys,
        leaflets,
        extensions,
        metrics,
        volumes,
        fit,
    })
}

/// The radius of the lumen surface `s` (u = θ/2π, z linear in v) at azimuth `theta` and height
/// `z`: u found by Newton on the azimuth of S(u, v).
fn surface_radius(s: &NurbsSurface<3>, theta: f64, z: f64) -> f64 {
    use std::f64::consts::PI;
    let mut e = s.workspace(2);
    let z0 = s.point_with(0.0, 0.0, &mut e)[2];
    let z1 = s.point_with(0.0, 1.0, &mut e)[2];
    let v = ((z - z0) / (z1 - z0)).clamp(0.0, 1.0);
    let mut u = (theta / (2.0 * PI)).rem_euclid(1.0);
    for _ in 0..6 {
        let d = s.derivatives_with(u, v, &mut e);
        let (x, xu) = (d.x, d.d1[0]);
        let r2 = x[0] * x[0] + x[1] * x[1];
        let miss = (x[1].atan2(x[0]) - theta + PI).rem_euclid(2.0 * PI) - PI;
        let slope = (x[0] * xu[1] - x[1] * xu[0]) / r2;
        if slope.is_nan() || slope <= 0.0 || miss.abs() < 1e-12 {
            break;
        }
        u = (u - miss / slope).rem_euclid(1.0);
    }
    let x = s.point_with(u, v, &mut e);
    x[0].hypot(x[1])
}

fn rename(e: GeometryError, from: &str, to: &str) -> GeometryError {
    match e {
        GeometryError::Parameter { field, detail } if field == from => GeometryError::Parameter {
            field: to.into(),
            detail,
        },
        e => e,
    }
}

/// Leaflet `k` stays in the lumen and in its sector (between commissures k and k + 1, where
/// the other two leaflets cannot reach), both to [`LUMEN_TOLERANCE`], sampled on a 40 × 40
/// grid.
fn check_leaflet(
    root: &Root,
    radius: &dyn Fn(f64, f64) -> f64,
    s: &NurbsSurface<3>,
    k: usize,
) -> Result<(), GeometryError> {
    use std::f64::consts::PI;
    let (ku, kv) = s.knot_vectors();
    let ((u0, u1), (v0, v1)) = (ku.domain(), kv.domain());
    let theta0 = root.commissure_angle(k);
    let mut e = s.workspace(0);
    // The worst excursions (cm) out of the lumen and out of the sector, and where.
    let mut outside = (0.0f64, [0.0; 2], [0.0; 3]);
    let mut across = (0.0f64, [0.0; 2], [0.0; 3]);
    for i in 0..=40 {
        for j in 0..=40 {
            let uv = [
                u0 + (u1 - u0) * i as f64 / 40.0,
                v0 + (v1 - v0) * j as f64 / 40.0,
            ];
            let x = s.point_with(uv[0], uv[1], &mut e);
            let r = x[0].hypot(x[1]);
            let theta = x[1].atan2(x[0]);
            let out = r - radius(theta, x[2]);
            if out > outside.0 {
                outside = (out, uv, x);
            }
            // Past a commissure line, as an arc at radius r (meaningless on the axis).
            if r > LUMEN_TOLERANCE {
                let rel = (theta - theta0 + PI / 3.0).rem_euclid(2.0 * PI) - PI / 3.0;
                let excess = r * (-rel).max(rel - 2.0 * PI / 3.0).max(0.0);
                if excess > across.0 {
                    across = (excess, uv, x);
                }
            }
        }
    }
    let field = "design.x1/x2/x3";
    let at = |(d, uv, x): (f64, [f64; 2], [f64; 3])| {
        format!(
            "by {d:.3} cm at (u, v) = ({:.3}, {:.3}), x = {x:.3?}",
            uv[0], uv[1]
        )
    };
    if outside.0 > LUMEN_TOLERANCE && outside.0 >= across.0 {
        return Err(GeometryError::param(
            field,
            format!("leaflet {} leaves the lumen {}", k + 1, at(outside)),
        ));
    }
    if across.0 > LUMEN_TOLERANCE {
        return Err(GeometryError::param(
            field,
            format!(
                "leaflet {} crosses a commissure line into a neighbour's sector {}: the leaflets would intersect",
                k + 1,
                at(across)
            ),
        ));
    }
    Ok(())
}

/// What `metrics.json` holds.
#[derive(Serialize)]
struct MetricsFile<'a> {
    design: &'a DesignCase,
    key_points: BTreeMap<String, [f64; 3]>,
    leaflets: Vec<LeafletMetricsJson>,
    #[serde(skip_serializing_if = "Option::is_none")]
    volumes: Option<&'a VolumeStats>,
    #[serde(skip_serializing_if = "Option::is_none")]
    image_fit: Option<FitJson<'a>>,
}

#[derive(Serialize)]
struct FitJson<'a> {
    rms_distance_cm: f64,
    max_distance_cm: f64,
    points: usize,
    repairs: &'a [String],
    frame: &'a crate::fit::Frame,
}

#[derive(Serialize)]
struct LeafletMetricsJson {
    free_edge_length_cm: f64,
    height_cm: f64,
    area_cm2: f64,
    belly_depth_cm: f64,
    gaussian_curvature_per_cm2: (f64, f64),
}

/// Writes the files of `d` into `dir` (created if needed); returns their paths.
///
/// # Errors
/// [`GeometryError::Io`] or an output error naming the file.
pub fn write(d: &DesignOutput, dir: &Path) -> Result<Vec<PathBuf>, GeometryError> {
    let io = |path: &Path| {
        let path = path.display().to_string();
        move |source| GeometryError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let mut files = Vec::new();
    // Lumen, wall, then the leaflets: the order of the IGES labels below.
    let mut all = vec![d.lumen.clone(), d.wall.clone()];
    all.extend(d.leaflets.iter().map(|(_, s)| s.clone()));
    let leaflet_surfaces = &all[2..];
    // The geometry file.
    let mut g = GeometryFile::default();
    let none = BTreeMap::new();
    g.surfaces
        .insert("lumen".into(), SurfaceSpec::from_surface(&d.lumen, &none));
    g.surfaces.insert(
        "wall_outer".into(),
        SurfaceSpec::from_surface(&d.wall, &none),
    );
    for (k, s) in leaflet_surfaces.iter().enumerate() {
        g.surfaces.insert(
            format!("leaflet_{}", k + 1),
            SurfaceSpec::from_surface(s, &none),
        );
    }
    for (k, s) in d.extensions.iter().enumerate() {
        g.surfaces.insert(
            format!("leaflet_{}_extended", k + 1),
            SurfaceSpec::from_surface(s, &none),
        );
    }
    if let Some(v) = &d.volumes {
        g.volumes
            .insert("lumen".into(), VolumeSpec::from_multipatch(&v.lumen()?));
        g.volumes
            .insert("wall".into(), VolumeSpec::from_multipatch(&v.wall()?));
    }
    let path = dir.join("geometry.json");
    g.write(&path)?;
    files.push(path);
    // Fabrication and CAD.
    let [nu, nv] = d.case.leaflet_elements;
    let path = dir.join("leaflets.stl");
    crate::export::write_stl(&path, leaflet_surfaces, 2 * nu.max(nv))?;
    files.push(path);
    let path = dir.join("design.igs");
    crate::iges::write_iges(
        &path,
        &all,
        &["LUMEN", "WALL", "LEAFLET1", "LEAFLET2", "LEAFLET3"],
    )?;
    files.push(path);
    let path = dir.join("design.png");
    crate::picture::write_png(&path, &d.lumen, &d.leaflets, &d.keys)?;
    files.push(path);
    crate::export::write_xdmf(dir, "design", &all, 2)?;
    files.push(dir.join("design.xdmf"));
    files.push(dir.join("design.h5"));
    if let Some(v) = &d.volumes {
        for (stem, mp) in [("lumen", v.lumen()?), ("wall", v.wall()?)] {
            crate::export::write_volume_xdmf(dir, stem, &mp, 1)?;
            files.push(dir.join(format!("{stem}.xdmf")));
            files.push(dir.join(format!("{stem}.h5")));
        }
    }
    // Metrics.
    let mut key_points = BTreeMap::new();
    for k in 0..3 {
        key_points.insert(
            format!("commissure_top_{}", k + 1),
            d.keys.commissure_tops[k].x,
        );
        key_points.insert(
            format!("commissure_bottom_{}", k + 1),
            d.keys.commissure_bottoms[k].x,
        );
        key_points.insert(format!("sinus_bottom_{}", k + 1), d.keys.sinus_bottoms[k].x);
    }
    let m = MetricsFile {
        design: &d.case,
        key_points,
        leaflets: d
            .metrics
            .iter()
            .map(|m| LeafletMetricsJson {
                free_edge_length_cm: m.free_edge_length,
                height_cm: m.height,
                area_cm2: m.area,
                belly_depth_cm: m.belly_depth,
                gaussian_curvature_per_cm2: m.gaussian_curvature,
            })
            .collect(),
        volumes: d.volumes.as_ref().map(|v| &v.stats),
        image_fit: d.fit.as_ref().map(|f| FitJson {
            rms_distance_cm: f.rms,
            max_distance_cm: f.max,
            points: f.points,
            repairs: &f.repairs,
            frame: &f.frame,
        }),
    };
    let path = dir.join("metrics.json");
    let text = serde_json::to_string_pretty(&m).expect("metrics serialize");
    std::fs::write(&path, text).map_err(io(&path))?;
    files.push(path);
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default case builds the paper's x*; its files read back (geometry file surfaces
    /// equal to the built ones, IGES surfaces equal, metrics as computed).
    #[test]
    fn the_default_design_builds_and_its_files_read_back() {
        let case = DesignCase::parse("").unwrap();
        assert_eq!(case, DesignCase::default());
        let d = build(&case).unwrap();
        let dir = std::env::temp_dir().join(format!("valsalva-design-{}", std::process::id()));
        let files = write(&d, &dir).unwrap();
        assert!(files.iter().all(|f| f.exists()), "{files:?}");
        let g = GeometryFile::read(&dir.join("geometry.json")).unwrap();
        let (l1, _) = g.surfaces["leaflet_1"].build("leaflet_1").unwrap();
        assert_eq!(l1.points(), d.leaflets[0].1.points());
        let (x1, _) = g.surfaces["leaflet_1_extended"]
            .build("leaflet_1_extended")
            .unwrap();
        assert_eq!(x1.points(), d.extensions[0].points());
        let igs = std::fs::read_to_string(dir.join("design.igs")).unwrap();
        let back = crate::iges::from_iges(&igs).unwrap();
        assert_eq!(back.len(), 5);
        assert_eq!(back[1].points(), d.wall.points());
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap())
                .unwrap();
        let h = m["leaflets"][0]["height_cm"].as_f64().unwrap();
        assert_eq!(h, d.metrics[0].height);
        // The volumes, as the fluid and the artery read them.
        let v = d.volumes.as_ref().unwrap();
        let lumen = g.volume("lumen").unwrap();
        assert_eq!(lumen.num_elements(), 66_960);
        assert_eq!(lumen.global_points(), v.lumen().unwrap().global_points());
        let wall = g.volume("wall").unwrap();
        assert_eq!(wall.num_elements(), 8_928);
        assert_eq!(
            wall.boundary_nodes("inner").unwrap().len(),
            lumen.boundary_nodes("lumen").unwrap().len()
        );
        let sj = m["volumes"]["min_scaled_jacobian_lumen"].as_f64().unwrap();
        assert!(sj >= 0.2, "{sj}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Over the paper's 36 designs no leaflet leaves the lumen or its sector.
    #[test]
    fn the_paper_design_space_is_admissible() {
        for x1 in [0.05, 0.25, 0.45] {
            for x2 in [0.1, 0.3, 0.5] {
                for x3 in [0.5, 0.8, 1.1, 1.4] {
                    let case = DesignCase {
                        x1,
                        x2,
                        x3,
                        leaflet_elements: [12, 12],
                        volumes: false,
                        ..DesignCase::default()
                    };
                    if let Err(e) = build(&case) {
                        panic!("({x1}, {x2}, {x3}): {e}");
                    }
                }
            }
        }
    }

    /// Bad cases are refused naming the field: an unknown key, a free edge pushed out through
    /// the wall, one that crosses the axis into its neighbours' sectors, a negative wall.
    #[test]
    fn bad_designs_are_refused_with_the_field_named() {
        let err = |text: &str| match DesignCase::parse(text).and_then(|c| build(&c).map(|_| ())) {
            Err(GeometryError::Parameter { field, detail }) => format!("{field}: {detail}"),
            other => panic!("{text}: {other:?}"),
        };
        assert!(err("[design]\nx4 = 1.0").contains("x4"));
        let out = err("[design]\nx1 = 4.0");
        assert!(
            out.contains("design.x1/x2/x3") && out.contains("leaves the lumen"),
            "{out}"
        );
        let cross = err("[design]\nx1 = -0.6");
        assert!(cross.contains("design.x1/x2/x3"), "{cross}");
        let ext = err("[design]\nleaflet_extension = 0.3");
        assert!(ext.starts_with("design.leaflet_extension"), "{ext}");
        let wall = err("[design]\nwall_thickness = -1.0");
        assert!(wall.starts_with("design.wall_thickness"), "{wall}");
        let root = err("[design.root]\nannulus_diameter = -2.6");
        assert!(root.starts_with("design.root.annulus_diameter"), "{root}");
        let leaf = err("[design]\nleaflet_elements = [1, 1]");
        assert!(leaf.starts_with("design.leaflet_elements"), "{leaf}");
        let morph = err("[design.volume]\naround = 12\nmorph_around = 5");
        assert!(morph.starts_with("design.volume.morph_around"), "{morph}");
    }
}
