//! A picture of a design for a quick look (`design.png`, 1600 × 800 pixels, no text).
//!
//! Left, the root seen from the aorta (orthographic along −z: x to the right, y up); right,
//! the root unrolled (the azimuth θ ∈ [0, 2π) to the right, the height z up, both to one scale,
//! the annulus radius per radian). Drawn:
//! - the lumen surface: grey iso-lines (every element edge of the top view's rim circles; in
//!   the unrolled view the annulus, the commissure heights and the sinotubular junction);
//! - each leaflet in its colour (red, blue, green for leaflets 1–3): thin iso-lines of its
//!   surface, its free edge thick, its belly curve of middle width;
//! - the key points as filled discs: commissure tops black, commissure-line bottoms orange,
//!   sinus bottoms purple.

use std::f64::consts::PI;
use std::path::Path;

use iga::surface::NurbsSurface;
use plotters::prelude::*;

use crate::GeometryError;
use crate::leaflets::LeafletCurves;
use crate::root::KeyPoints;

/// The views a line is drawn in: (top, unrolled).
type InViews = (bool, bool);

/// Width and height of the picture (pixels).
pub const SIZE: (u32, u32) = (1600, 800);

/// Leaflet colours.
pub const LEAFLET_COLOURS: [RGBColor; 3] = [
    RGBColor(228, 26, 28),
    RGBColor(55, 126, 184),
    RGBColor(77, 175, 74),
];
/// Key-point colours: commissure tops, commissure-line bottoms, sinus bottoms.
pub const KEY_COLOURS: [RGBColor; 3] = [
    RGBColor(0, 0, 0),
    RGBColor(255, 127, 0),
    RGBColor(152, 78, 163),
];

/// The two views' maps from a point to pixels.
#[derive(Clone, Copy, Debug)]
pub struct Views {
    /// Pixels per cm in the top view.
    top_scale: f64,
    /// Pixels per cm (and per annulus-radius radian) in the unrolled view.
    side_scale: f64,
    /// Annulus radius (cm per radian in the unrolled view).
    radius: f64,
    /// Height range drawn.
    z: (f64, f64),
}

impl Views {
    /// The views that fit `lumen` (u = θ/2π, z linear in v).
    pub fn new(lumen: &NurbsSurface<3>) -> Self {
        let mut e = lumen.workspace(0);
        let mut rmax = 0.0f64;
        for i in 0..=72 {
            for j in 0..=40 {
                let x = lumen.point_with(i as f64 / 72.0, j as f64 / 40.0, &mut e);
                rmax = rmax.max(x[0].hypot(x[1]));
            }
        }
        let z0 = lumen.point_with(0.0, 0.0, &mut e)[2];
        let z1 = lumen.point_with(0.0, 1.0, &mut e)[2];
        let a = lumen.point_with(0.0, (0.0 - z0) / (z1 - z0), &mut e);
        let radius = a[0].hypot(a[1]);
        let half = f64::from(SIZE.0) / 2.0;
        let h = f64::from(SIZE.1);
        Self {
            top_scale: 0.45 * h / rmax,
            side_scale: (0.9 * half / (2.0 * PI * radius)).min(0.9 * h / (z1 - z0)),
            radius,
            z: (z0, z1),
        }
    }

    /// The pixel of `x` in the top view.
    pub fn top(&self, x: &[f64; 3]) -> (i32, i32) {
        let c = (f64::from(SIZE.0) / 4.0, f64::from(SIZE.1) / 2.0);
        (
            (c.0 + self.top_scale * x[0]).round() as i32,
            (c.1 - self.top_scale * x[1]).round() as i32,
        )
    }

    /// The pixel of `x` in the unrolled view (θ in [0, 2π)).
    pub fn side(&self, x: &[f64; 3]) -> (i32, i32) {
        let theta = x[1].atan2(x[0]).rem_euclid(2.0 * PI);
        self.side_at(theta, x[2])
    }

    fn side_at(&self, theta: f64, z: f64) -> (i32, i32) {
        let half = f64::from(SIZE.0) / 2.0;
        let h = f64::from(SIZE.1);
        let w = 2.0 * PI * self.radius * self.side_scale;
        let zh = (self.z.1 - self.z.0) * self.side_scale;
        (
            (half + 0.5 * (half - w) + self.side_scale * self.radius * theta).round() as i32,
            (0.5 * (h + zh) - self.side_scale * (z - self.z.0)).round() as i32,
        )
    }
}

fn draw_err(path: &Path, e: impl std::fmt::Display) -> GeometryError {
    GeometryError::Io {
        path: path.display().to_string(),
        source: std::io::Error::other(e.to_string()),
    }
}

/// Writes the picture of the design (lumen, leaflets with their curves, key points) to
/// `path`.
///
/// # Errors
/// [`GeometryError::Io`] when the file cannot be written.
pub fn write_png(
    path: &Path,
    lumen: &NurbsSurface<3>,
    leaflets: &[(LeafletCurves, NurbsSurface<3>)],
    keys: &KeyPoints,
) -> Result<(), GeometryError> {
    let v = Views::new(lumen);
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
    let grey = RGBColor(190, 190, 190);
    let mut e = lumen.workspace(0);
    let sample = |f: &mut dyn FnMut(f64) -> [f64; 3], n: usize| -> Vec<[f64; 3]> {
        (0..=n).map(|k| f(k as f64 / n as f64)).collect()
    };
    // Each line with the views it is drawn in: (top, unrolled).
    let mut lines: Vec<(Vec<[f64; 3]>, ShapeStyle, InViews)> = Vec::new();
    // Lumen: rim circles (top view) at the element lines of v; the unrolled view's annulus,
    // commissure-bottom and junction heights come from the key points' rows below.
    let (_, kv) = lumen.knot_vectors();
    let rows: Vec<f64> = kv.elements().map(|(_, lo, _)| lo).chain([1.0]).collect();
    for vr in rows {
        let pts = sample(&mut |t| lumen.point_with(t, vr, &mut e), 144);
        lines.push((pts, grey.stroke_width(1), (true, false)));
    }
    for z in [
        0.0,
        keys.commissure_bottoms[0].x[2],
        keys.commissure_tops[0].x[2],
    ] {
        let vv = (z - v.z.0) / (v.z.1 - v.z.0);
        let pts = sample(&mut |t| lumen.point_with(t, vv, &mut e), 288);
        lines.push((pts, grey.stroke_width(2), (false, true)));
    }
    for (k, (c, s)) in leaflets.iter().enumerate() {
        let col = LEAFLET_COLOURS[k % 3];
        let mut es = s.workspace(0);
        let (ku, kv) = s.knot_vectors();
        let ((u0, u1), (v0, v1)) = (ku.domain(), kv.domain());
        for i in 0..=8 {
            let uu = u0 + (u1 - u0) * i as f64 / 8.0;
            let vv = v0 + (v1 - v0) * i as f64 / 8.0;
            let a = sample(&mut |t| s.point_with(uu, v0 + (v1 - v0) * t, &mut es), 60);
            let b = sample(&mut |t| s.point_with(u0 + (u1 - u0) * t, vv, &mut es), 60);
            lines.push((a, col.mix(0.5).stroke_width(1), (true, true)));
            lines.push((b, col.mix(0.5).stroke_width(1), (true, true)));
        }
        lines.push((
            sample(&mut |t| c.free_edge.point(t), 100),
            col.stroke_width(4),
            (true, true),
        ));
        lines.push((
            sample(&mut |t| c.belly.point(t), 100),
            col.stroke_width(2),
            (true, true),
        ));
    }
    for (pts, style, (in_top, in_side)) in &lines {
        if *in_top {
            root.draw(&PathElement::new(
                pts.iter().map(|x| v.top(x)).collect::<Vec<_>>(),
                *style,
            ))
            .map_err(|e| draw_err(path, e))?;
        }
        if !*in_side {
            continue;
        }
        // The unrolled view, split where θ wraps.
        let mut run: Vec<(i32, i32)> = Vec::new();
        let mut last: Option<f64> = None;
        for x in pts {
            let th = x[1].atan2(x[0]).rem_euclid(2.0 * PI);
            if last.is_some_and(|l| (th - l).abs() > PI) {
                root.draw(&PathElement::new(std::mem::take(&mut run), *style))
                    .map_err(|e| draw_err(path, e))?;
            }
            run.push(v.side(x));
            last = Some(th);
        }
        root.draw(&PathElement::new(run, *style))
            .map_err(|e| draw_err(path, e))?;
    }
    for (kind, pts) in [
        &keys.commissure_tops,
        &keys.commissure_bottoms,
        &keys.sinus_bottoms,
    ]
    .iter()
    .enumerate()
    {
        for p in pts.iter() {
            for px in [v.top(&p.x), v.side(&p.x)] {
                root.draw(&Circle::new(px, 7, KEY_COLOURS[kind].filled()))
                    .map_err(|e| draw_err(path, e))?;
            }
        }
    }
    root.present().map_err(|e| draw_err(path, e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::{DesignCase, build};

    /// The picture is written at its size, and the pixels where the views put the key points
    /// carry the key points' colours (drawn last, on top).
    #[test]
    fn the_picture_shows_the_key_points_where_they_are() {
        let d = build(&DesignCase {
            volumes: false,
            ..DesignCase::default()
        })
        .unwrap();
        let dir = std::env::temp_dir().join(format!("valsalva-png-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("design.png");
        write_png(&path, &d.lumen, &d.leaflets, &d.keys).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(img.dimensions(), SIZE);
        let v = Views::new(&d.lumen);
        let sets = [
            &d.keys.commissure_tops,
            &d.keys.commissure_bottoms,
            &d.keys.sinus_bottoms,
        ];
        // In the top view a commissure top and its bottom share a pixel: check the sinus
        // bottoms and (drawn after the tops) the commissure bottoms there; all in the side view.
        for (kind, pts) in sets.iter().enumerate() {
            for p in pts.iter() {
                let mut at = vec![v.side(&p.x)];
                if kind > 0 {
                    at.push(v.top(&p.x));
                }
                for (x, y) in at {
                    let c = img.get_pixel(x as u32, y as u32).0;
                    let want = KEY_COLOURS[kind];
                    assert_eq!(c, [want.0, want.1, want.2], "key point {kind} at {:?}", p.x);
                }
            }
        }
        // The free edge of leaflet 1 is drawn in its colour a quarter along (top view).
        let (c, _) = &d.leaflets[0];
        let (x, y) = v.top(&c.free_edge.point(0.25));
        let col = img.get_pixel(x as u32, y as u32).0;
        let want = LEAFLET_COLOURS[0];
        assert_eq!(col, [want.0, want.1, want.2]);
    }
}
