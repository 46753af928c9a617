//! A segmented surface made fit for fitting: welded, checked (open, non-manifold, units),
//! repaired (inconsistent or inverted normals, flat caps) with every repair reported, and
//! its frame (the axis through the rims' centroids).

use super::*;

impl TriMesh {
    /// The same surface with vertices closer than 1e-7 of the bounding-box diagonal merged.
    pub fn welded(self) -> Self {
        let (lo, hi) = self.bounds();
        let tol = 1e-7 * norm(&sub(&hi, &lo)).max(f64::MIN_POSITIVE);
        let mut index = HashMap::new();
        let mut vertices = Vec::new();
        let map: Vec<usize> = self
            .vertices
            .iter()
            .map(|p| {
                let key = p.map(|x| (x / tol).round() as i64);
                *index.entry(key).or_insert_with(|| {
                    vertices.push(*p);
                    vertices.len() - 1
                })
            })
            .collect();
        let triangles = self.triangles.iter().map(|t| t.map(|i| map[i])).collect();
        Self {
            vertices,
            triangles,
        }
    }

    pub(super) fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in &self.vertices {
            for c in 0..3 {
                lo[c] = lo[c].min(p[c]);
                hi[c] = hi[c].max(p[c]);
            }
        }
        (lo, hi)
    }

    pub(super) fn area_normal(&self, t: &[usize; 3]) -> [f64; 3] {
        let [a, b, c] = t.map(|i| self.vertices[i]);
        cross(&sub(&b, &a), &sub(&c, &a)).map(|x| 0.5 * x)
    }

    /// Edges (sorted vertex pairs) → the triangles that have them.
    pub(super) fn edges(&self) -> HashMap<(usize, usize), Vec<usize>> {
        let mut e: HashMap<(usize, usize), Vec<usize>> = HashMap::new();
        for (k, t) in self.triangles.iter().enumerate() {
            for s in 0..3 {
                let (a, b) = (t[s], t[(s + 1) % 3]);
                e.entry((a.min(b), a.max(b))).or_default().push(k);
            }
        }
        e
    }

    /// The boundary loops (edges of one triangle), as vertex lists.
    pub(super) fn boundary_loops(&self) -> Vec<Vec<usize>> {
        let mut next: HashMap<usize, Vec<usize>> = HashMap::new();
        for ((a, b), ts) in self.edges() {
            if ts.len() == 1 {
                next.entry(a).or_default().push(b);
                next.entry(b).or_default().push(a);
            }
        }
        let mut seen = std::collections::HashSet::new();
        let mut loops = Vec::new();
        let mut starts: Vec<usize> = next.keys().copied().collect();
        starts.sort_unstable();
        for s in starts {
            if !seen.insert(s) {
                continue;
            }
            let mut lp = vec![s];
            let mut stack = vec![s];
            while let Some(v) = stack.pop() {
                for &w in &next[&v] {
                    if seen.insert(w) {
                        lp.push(w);
                        stack.push(w);
                    }
                }
            }
            loops.push(lp);
        }
        loops
    }

    /// Checks the surface and repairs what can be repaired (see the module's documentation);
    /// returns the repairs made and the axis frame (origin at the centroid).
    ///
    /// # Errors
    /// `image` naming the defect and where it is.
    pub fn prepare(
        &mut self,
        axis: Option<[[f64; 3]; 2]>,
    ) -> Result<(Vec<String>, Frame), GeometryError> {
        let mut repairs = Vec::new();
        if self.triangles.is_empty() {
            return Err(bad("the surface has no triangles".into()));
        }
        let (lo, hi) = self.bounds();
        let size = norm(&sub(&hi, &lo));
        let before = self.triangles.len();
        let tiny = 1e-14 * size * size;
        let verts = &self.vertices;
        self.triangles.retain(|t| {
            let [a, b, c] = t.map(|i| verts[i]);
            t[0] != t[1]
                && t[1] != t[2]
                && t[0] != t[2]
                && norm(&cross(&sub(&b, &a), &sub(&c, &a))) > tiny
        });
        if self.triangles.len() < before {
            repairs.push(format!(
                "dropped {} degenerate triangles",
                before - self.triangles.len()
            ));
        }
        // Manifold: no edge of more than two triangles.
        let edges = self.edges();
        if let Some(((a, b), ts)) = edges.iter().find(|(_, ts)| ts.len() > 2) {
            let m: [f64; 3] =
                std::array::from_fn(|c| 0.5 * (self.vertices[*a][c] + self.vertices[*b][c]));
            return Err(bad(format!(
                "non-manifold surface: the edge at {m:.4?} belongs to {} triangles",
                ts.len()
            )));
        }
        // Consistent orientation, by a walk over the triangles' neighbours.
        let n = self.triangles.len();
        let mut flip = vec![None::<bool>; n];
        let mut flipped = 0;
        for seed in 0..n {
            if flip[seed].is_some() {
                continue;
            }
            flip[seed] = Some(false);
            let mut stack = vec![seed];
            while let Some(k) = stack.pop() {
                let t = self.oriented(k, flip[k].expect("set"));
                for s in 0..3 {
                    let (a, b) = (t[s], t[(s + 1) % 3]);
                    for &m in &edges[&(a.min(b), a.max(b))] {
                        if m == k {
                            continue;
                        }
                        // The neighbour must traverse the edge b → a.
                        let tm = self.triangles[m];
                        let same = (0..3).any(|r| tm[r] == a && tm[(r + 1) % 3] == b);
                        match flip[m] {
                            None => {
                                flip[m] = Some(same);
                                flipped += usize::from(same);
                                stack.push(m);
                            }
                            Some(f) if f != same => {
                                let p = self.vertices[a];
                                return Err(bad(format!(
                                    "the surface cannot be oriented (a Möbius-like fold) near {p:.4?}"
                                )));
                            }
                            Some(_) => {}
                        }
                    }
                }
            }
        }
        if flipped > 0 {
            for (k, f) in flip.iter().enumerate() {
                if *f == Some(true) {
                    self.triangles[k].swap(1, 2);
                }
            }
            repairs.push(format!(
                "reoriented {flipped} triangles to agree with their neighbours"
            ));
        }
        // Two open ends; a capped surface loses its caps (found with the principal axis).
        let mut loops = self.boundary_loops();
        if loops.is_empty() {
            let removed = self.remove_caps(&self.frame(axis, None)?);
            repairs.push(format!("removed {removed} triangles of flat end caps"));
        }
        // Only vertices of the remaining triangles are the surface (caps' and degenerate
        // triangles' vertices would pull the fit and bias the units check).
        let dropped = self.compact();
        if dropped > 0 {
            repairs.push(format!("dropped {dropped} vertices no triangle uses"));
            loops = self.boundary_loops();
        }
        if loops.len() != 2 {
            let holes: Vec<String> = loops
                .iter()
                .map(|l| format!("{:.3?}", self.vertices[l[0]]))
                .collect();
            return Err(bad(format!(
                "open surface: {} boundary loops where a tube has its two ends (loops at {})",
                loops.len(),
                holes.join(", ")
            )));
        }
        // The axis frame: through the rims' centroids unless given.
        let rims: Vec<[f64; 3]> = loops
            .iter()
            .map(|l| {
                std::array::from_fn(|d| {
                    l.iter().map(|&i| self.vertices[i][d]).sum::<f64>() / l.len() as f64
                })
            })
            .collect();
        let frame = self.frame(axis, Some([rims[0], rims[1]]))?;
        // Outward normals.
        let mut outward = 0.0;
        for t in &self.triangles {
            let an = self.area_normal(t);
            let c: [f64; 3] =
                std::array::from_fn(|d| t.iter().map(|&i| self.vertices[i][d]).sum::<f64>() / 3.0);
            let y = frame.local(&c);
            let radial = frame.world(&[y[0], y[1], 0.0]);
            let radial = sub(&radial, &frame.origin);
            outward += dot(&an, &radial);
        }
        if outward < 0.0 {
            self.triangles.iter_mut().for_each(|t| t.swap(1, 2));
            repairs.push("the normals pointed into the lumen: turned outward".into());
        }
        // Units: an aortic root's radius.
        let mean_r = self
            .vertices
            .iter()
            .map(|p| {
                let y = frame.local(p);
                y[0].hypot(y[1])
            })
            .sum::<f64>()
            / self.vertices.len() as f64;
        if !(0.3..=3.0).contains(&mean_r) {
            let hint = if mean_r > 3.0 {
                format!(
                    "is the file in mm (units = \"mm\" gives {:.3} cm) or m?",
                    mean_r / 10.0
                )
            } else {
                format!(
                    "is the file in m (units = \"m\" gives {:.3} cm)?",
                    mean_r * 100.0
                )
            };
            return Err(GeometryError::param(
                "image.units",
                format!(
                    "the mean lumen radius is {mean_r:.4} cm, not an aortic root's (0.3–3 cm): {hint}"
                ),
            ));
        }
        Ok((repairs, frame))
    }

    /// The principal direction of the weighted points `cents` about `c`.
    pub(super) fn principal_direction(&self, cents: &[([f64; 3], f64)], c: &[f64; 3]) -> [f64; 3] {
        let mut cov = [[0.0; 3]; 3];
        for (x, a) in cents {
            let y = sub(x, c);
            for i in 0..3 {
                for j in 0..3 {
                    cov[i][j] += a * y[i] * y[j];
                }
            }
        }
        let mut v = [1.0, 0.7, 0.3];
        for _ in 0..200 {
            let w: [f64; 3] = std::array::from_fn(|i| dot(&cov[i], &v));
            let l = norm(&w);
            v = w.map(|x| x / l);
        }
        v
    }

    /// Drops the vertices no triangle uses (the others keep their order), renumbering the
    /// triangles; returns how many.
    pub(super) fn compact(&mut self) -> usize {
        let mut used = vec![false; self.vertices.len()];
        self.triangles
            .iter()
            .flatten()
            .for_each(|&i| used[i] = true);
        let mut map = vec![usize::MAX; self.vertices.len()];
        let mut vertices = Vec::with_capacity(self.vertices.len());
        for (i, x) in self.vertices.iter().enumerate() {
            if used[i] {
                map[i] = vertices.len();
                vertices.push(*x);
            }
        }
        self.triangles
            .iter_mut()
            .flatten()
            .for_each(|i| *i = map[*i]);
        let dropped = self.vertices.len() - vertices.len();
        self.vertices = vertices;
        dropped
    }

    pub(super) fn oriented(&self, k: usize, flip: bool) -> [usize; 3] {
        let t = self.triangles[k];
        if flip { [t[0], t[2], t[1]] } else { t }
    }

    /// Removes the triangles of flat caps: normal within 25° of the axis, within 2 % of the
    /// length of an end.
    pub(super) fn remove_caps(&mut self, frame: &Frame) -> usize {
        let z: Vec<f64> = self.vertices.iter().map(|p| frame.local(p)[2]).collect();
        let (z0, z1) = z
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(*v), b.max(*v))
            });
        let tol = 0.02 * (z1 - z0);
        let before = self.triangles.len();
        let axis = frame.axes[2];
        let keep: Vec<bool> = self
            .triangles
            .iter()
            .map(|t| {
                let an = self.area_normal(t);
                let c = dot(&an, &axis).abs() / norm(&an);
                let zc = t.iter().map(|&i| z[i]).sum::<f64>() / 3.0;
                !(c > 25f64.to_radians().cos() && (zc - z0 < tol || z1 - zc < tol))
            })
            .collect();
        let mut k = 0;
        self.triangles.retain(|_| {
            k += 1;
            keep[k - 1]
        });
        before - self.triangles.len()
    }

    /// The axis frame: given; else through the rims' centroids `rims`; else the principal
    /// direction of the triangle centroids (power iteration on their covariance). Computed
    /// axes point from the end nearer the widest part to the other.
    pub(super) fn frame(
        &self,
        axis: Option<[[f64; 3]; 2]>,
        rims: Option<[[f64; 3]; 2]>,
    ) -> Result<Frame, GeometryError> {
        let mut area = 0.0;
        let mut c = [0.0; 3];
        let cents: Vec<([f64; 3], f64)> = self
            .triangles
            .iter()
            .map(|t| {
                let a = norm(&self.area_normal(t));
                let x: [f64; 3] = std::array::from_fn(|d| {
                    t.iter().map(|&i| self.vertices[i][d]).sum::<f64>() / 3.0
                });
                (x, a)
            })
            .collect();
        for (x, a) in &cents {
            area += a;
            for d in 0..3 {
                c[d] += a * x[d];
            }
        }
        let c = c.map(|v| v / area);
        let e3 = if let Some([p, q]) = axis {
            let d = sub(&q, &p);
            let l = norm(&d);
            if !(l > 0.0 && l.is_finite()) {
                return Err(GeometryError::param(
                    "image.axis",
                    "the two axis points must differ".into(),
                ));
            }
            d.map(|v| v / l)
        } else {
            let mut v = if let Some([p, q]) = rims {
                let d = sub(&q, &p);
                d.map(|x| x / norm(&d))
            } else {
                self.principal_direction(&cents, &c)
            };
            // From the end nearer the widest part (the sinuses, next to the annulus) to the
            // other.
            let zr: Vec<(f64, f64)> = self
                .vertices
                .iter()
                .map(|x| {
                    let y = sub(x, &c);
                    let z = dot(&y, &v);
                    (z, norm(&std::array::from_fn(|d| y[d] - z * v[d])))
                })
                .collect();
            let (z0, z1) = zr
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (z, _)| {
                    (a.min(*z), b.max(*z))
                });
            let mut by_r: Vec<&(f64, f64)> = zr.iter().collect();
            by_r.sort_by(|a, b| b.1.total_cmp(&a.1));
            let top = &by_r[..by_r.len().div_ceil(100)];
            let z_wide = top.iter().map(|(z, _)| z).sum::<f64>() / top.len() as f64;
            if z1 - z_wide < z_wide - z0 {
                v = v.map(|x| -x);
            }
            v
        };
        let helper = if e3[0].abs() < 0.9 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let e1 = {
            let w = cross(&helper, &e3);
            let w = cross(&e3, &w);
            let l = norm(&w);
            w.map(|x| x / l)
        };
        let e2 = cross(&e3, &e1);
        // The axis passes through the given line's or the rims' first point.
        let origin = match (axis, rims) {
            (Some([p, _]), _) | (None, Some([p, _])) => p,
            (None, None) => c,
        };
        Ok(Frame {
            origin,
            axes: [e1, e2, e3],
        })
    }
}
