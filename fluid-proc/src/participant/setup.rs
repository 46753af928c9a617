//! The fluid participant's setup: the mesh, the solver and its boundary conditions, the
//! wall, the immersed points, probes and planes, and the fields it declares.

use super::*;

impl FluidParticipant {
    /// Builds the solver with its boundary conditions and declares the fields.
    pub(super) fn setup(&mut self, cfg: &Configure) -> SolverResult<Vec<FieldDecl>> {
        let p = &self.params;
        if !(p.newton_rtol > 0.0 && p.newton_rtol < 1.0) {
            return Err(FluidError::parameter(
                "newton_rtol",
                format!("must lie in (0, 1), got {}", p.newton_rtol),
            )
            .into());
        }
        let mesh = p.mesh.build(std::path::Path::new(&cfg.case_dir))?;
        let fluid = Fluid {
            density: p.density,
            viscosity: p.viscosity,
        };
        let mut s = FluidSolver::new(mesh, fluid, p.stabilization.build()?)?;
        self.pressure_inputs.clear();
        self.pressure_tables.clear();
        self.timed_velocities.clear();
        self.traction_faces.clear();
        // Velocity faces first, no-slip last (they win on shared control points).
        let mut held = std::collections::HashSet::new();
        for b in p.boundary.iter().filter(|b| b.kind == "noslip") {
            // (An unknown face is reported, naming its field, below.)
            if let Ok(d) = s.velocity_data(&[b.face.as_str()], [true; 3], |_| [0.0; 3]) {
                held.extend(d.into_iter().map(|(k, _)| k));
            }
        }
        let mut order: Vec<usize> = (0..p.boundary.len()).collect();
        order.sort_by_key(|&k| p.boundary[k].kind == "noslip");
        for k in order {
            let b = &p.boundary[k];
            let field = |f: &str| format!("boundary[{k}].{f}");
            let named = |e: FluidError| -> FluidError {
                match e {
                    FluidError::Parameter { detail, .. } => {
                        FluidError::parameter(&field("face"), detail)
                    }
                    e => e,
                }
            };
            let pressure = || -> Result<f64, FluidError> {
                match (&b.value, b.value_mmhg) {
                    (Some(_), Some(_)) => Err(FluidError::parameter(
                        &field("value"),
                        "give `value` or `value_mmhg`, not both",
                    )),
                    (Some(v), None) => v
                        .as_float()
                        .or_else(|| v.as_integer().map(|i| i as f64))
                        .ok_or_else(|| {
                            FluidError::parameter(
                                &field("value"),
                                "a pressure in dyn/cm² (a number)",
                            )
                        }),
                    (None, Some(m)) => Ok(m * MMHG),
                    (None, None) => Ok(0.0),
                }
            };
            let need = |v: Option<f64>, f: &str| -> Result<f64, FluidError> {
                match v {
                    Some(x) if x.is_finite() && x >= 0.0 => Ok(x),
                    Some(x) => Err(FluidError::parameter(
                        &field(f),
                        format!("must be finite and ≥ 0, got {x}"),
                    )),
                    None => Err(FluidError::parameter(
                        &field(f),
                        format!("needed for kind `{}`", b.kind),
                    )),
                }
            };
            match b.kind.as_str() {
                "noslip" => s
                    .set_velocity(&[b.face.as_str()], |_| [0.0; 3])
                    .map_err(named)?,
                "velocity" => {
                    let v: [f64; 3] =
                        b.value
                            .clone()
                            .and_then(|v| v.try_into().ok())
                            .ok_or_else(|| {
                                FluidError::parameter(
                                    &field("value"),
                                    "a velocity [ux, uy, uz] in cm/s",
                                )
                            })?;
                    let mut which = [b.components.is_none(); 3];
                    for &c in b.components.iter().flatten() {
                        if c > 2 {
                            return Err(FluidError::parameter(
                                &field("components"),
                                format!("components are 0, 1, 2, got {c}"),
                            )
                            .into());
                        }
                        which[c] = true;
                    }
                    if let Some(q) = &b.parabola
                        && (q.axis > 2 || q.hi <= q.lo || !q.lo.is_finite() || !q.hi.is_finite())
                    {
                        return Err(FluidError::parameter(
                            &field("parabola"),
                            format!("need axis 0–2 and finite lo < hi, got {q:?}"),
                        )
                        .into());
                    }
                    if let Some(w) = &b.pulse
                        && !(w.period > 0.0
                            && w.ramp >= 0.0
                            && [w.mean, w.amplitude, w.period, w.ramp]
                                .iter()
                                .all(|x| x.is_finite()))
                    {
                        return Err(FluidError::parameter(
                            &field("pulse"),
                            format!("need finite values, period > 0 and ramp ≥ 0, got {w:?}"),
                        )
                        .into());
                    }
                    let q = b.parabola;
                    let mut data = s
                        .velocity_data(&[b.face.as_str()], which, |x| {
                            let g = q.map_or(1.0, |q| q.at(x));
                            [g * v[0], g * v[1], g * v[2]]
                        })
                        .map_err(named)?;
                    match b.pulse {
                        None => s.set_velocity_data(&data, 1.0),
                        Some(pulse) => {
                            // No-slip faces keep the control points they share with it.
                            data.retain(|(k, _)| !held.contains(k));
                            let face = params::TimedVelocity { data, pulse };
                            face.set(&mut s, 0.0);
                            self.timed_velocities.push(face);
                        }
                    }
                }
                "pressure" | "resistance" | "windkessel" => {
                    let t = s
                        .add_traction(&b.face, 0.0, b.backflow)
                        .map_err(|e| match e {
                            FluidError::Parameter { field: f, detail } if f == "backflow" => {
                                FluidError::parameter(&field("backflow"), detail)
                            }
                            e => named(e),
                        })?;
                    self.traction_faces.push(b.face.clone());
                    match b.kind.as_str() {
                        "pressure" => {
                            let given = [
                                b.input.is_some(),
                                b.value.is_some() || b.value_mmhg.is_some(),
                                b.table_mmhg.is_some(),
                                b.table_csv.is_some(),
                            ];
                            if given.iter().filter(|&&g| g).count() > 1 {
                                return Err(FluidError::parameter(
                                    &field("input"),
                                    "give one of `input`, a value, `table_mmhg` and `table_csv`",
                                )
                                .into());
                            }
                            let table = b.table_mmhg.is_some() || b.table_csv.is_some();
                            if b.period.is_some() && !table {
                                return Err(FluidError::parameter(
                                    &field("period"),
                                    "a period belongs to a `table_mmhg` or `table_csv`",
                                )
                                .into());
                            }
                            let rows = match (&b.table_mmhg, &b.table_csv) {
                                (Some(rows), _) => Some((rows.clone(), field("table_mmhg"))),
                                (None, Some(file)) => {
                                    let f = field("table_csv");
                                    let path = std::path::Path::new(&cfg.case_dir).join(file);
                                    Some((read_csv_mmhg(&path, &f)?, f))
                                }
                                (None, None) => None,
                            };
                            if let Some(input) = &b.input {
                                self.pressure_inputs.push((input.clone(), t));
                            } else if let Some((rows, f)) = rows {
                                let tab = PressureTable::from_mmhg(&rows, b.period, &f)?;
                                s.set_pressure(t, tab.at(0.0));
                                self.pressure_tables.push((tab, t));
                            } else {
                                s.set_pressure(t, pressure()?);
                            }
                        }
                        "resistance" => {
                            let p0 = match (b.p0, b.p0_mmhg) {
                                (Some(_), Some(_)) => {
                                    return Err(FluidError::parameter(
                                        &field("p0"),
                                        "give `p0` or `p0_mmhg`, not both",
                                    )
                                    .into());
                                }
                                (Some(v), None) => v,
                                (None, Some(m)) => m * MMHG,
                                (None, None) => 0.0,
                            };
                            s.set_resistance(t, p0, need(b.r, "r")?);
                        }
                        _ => {
                            let (rp, c, rd) =
                                (need(b.rp, "rp")?, need(b.c, "c")?, need(b.rd, "rd")?);
                            if c <= 0.0 || rd <= 0.0 {
                                return Err(FluidError::parameter(
                                    &field("c"),
                                    "c and rd must be positive",
                                )
                                .into());
                            }
                            s.set_outlet(
                                t,
                                Outlet::Windkessel(Rcr {
                                    rp,
                                    c,
                                    rd,
                                    pd: b.pd,
                                    pc: b.pd,
                                }),
                            );
                        }
                    }
                }
                other => {
                    return Err(FluidError::parameter(
                        &field("kind"),
                        format!("`{other}`: expected noslip, velocity, pressure, resistance or windkessel"),
                    )
                    .into());
                }
            }
        }
        let immersed = self.params.immersed.is_some();
        if immersed {
            for f in IMMERSED_INPUTS {
                if !cfg.inputs.iter().any(|i| i == f) {
                    return Err(format!(
                        "fluid: with `immersed` it reads `{f}` (add it to `reads`)"
                    )
                    .into());
                }
            }
            if let Some(m) = self
                .params
                .immersed
                .as_ref()
                .and_then(|i| i.multiplier.as_ref())
                && !cfg.inputs.iter().any(|i| i == m)
            {
                return Err(format!(
                    "fluid: `immersed.multiplier` names `{m}`, which it does not read (add it to `reads`)"
                )
                .into());
            }
        }
        self.wall = match &self.params.wall {
            Some(w) => {
                s.check_boundary("wall.face", &w.face)?;
                let nodes = s.mesh().boundary_nodes(&w.face)?;
                if !(w.stiffening.is_finite() && w.stiffening >= 0.0) {
                    return Err(FluidError::parameter(
                        "wall.stiffening",
                        format!("must be finite and ≥ 0, got {}", w.stiffening),
                    )
                    .into());
                }
                let motion = MeshMotion::new(s.mesh(), &[w.face.as_str()], w.stiffening)?;
                let (reference, _) = s.mesh().global_points();
                Some(Wall {
                    face: w.face.clone(),
                    motion,
                    nodes,
                    reference,
                    perm: None,
                })
            }
            None => None,
        };
        let nw = self.wall.as_ref().map_or(0, |w| w.nodes.len());
        if nw > 0 {
            for f in WALL_INPUTS {
                if !cfg.inputs.iter().any(|i| i == f) {
                    return Err(
                        format!("fluid: with `wall` it reads `{f}` (add it to `reads`)").into(),
                    );
                }
            }
        }
        let mut decl = Vec::new();
        for name in &cfg.inputs {
            let len = if self.pressure_inputs.iter().any(|(f, _)| f == name) {
                1
            } else if WALL_INPUTS.contains(&name.as_str()) && nw > 0 {
                3 * nw
            } else {
                // The shell's quadrature points decide these lengths; `solve` checks that
                // they agree with one another.
                match (name.as_str(), &self.params.immersed) {
                    ("qp_position" | "qp_velocity" | "qp_normal" | "qp_weight", Some(_)) => {
                        decl.push(FieldDecl::any(name.clone()));
                        continue;
                    }
                    (m, Some(i)) if i.multiplier.as_deref() == Some(m) => {
                        decl.push(FieldDecl::any(name.clone()));
                        continue;
                    }
                    (other, _) => {
                        return Err(format!(
                            "fluid: input `{other}` is not one it reads (the `input` of a pressure boundary; \
                             qp_position, qp_velocity, qp_normal, qp_weight and the multiplier with `immersed`; \
                             lumen_reference, lumen_displacement, lumen_velocity with `wall`)"
                        )
                        .into());
                    }
                }
            };
            decl.push(FieldDecl::fixed(name.clone(), len));
        }
        for name in &cfg.outputs {
            let face_field = self
                .traction_faces
                .iter()
                .any(|f| *name == format!("{f}_flow_rate") || *name == format!("{f}_pressure"));
            let len = if face_field {
                1
            } else if IMMERSED_OUTPUTS.contains(&name.as_str()) && immersed {
                decl.push(FieldDecl::follows(name.clone(), "qp_weight", 3));
                continue;
            } else if name == WALL_FORCE && nw > 0 {
                3 * nw
            } else {
                return Err(format!(
                    "fluid: output `{name}` is not one it writes (<face>_flow_rate and <face>_pressure of the traction faces {:?}; qp_fluid_velocity and qp_force with `immersed`)",
                    self.traction_faces
                )
                .into());
            };
            decl.push(FieldDecl::fixed(name.clone(), len));
        }
        for (k, face) in self.params.wss.iter().enumerate() {
            s.check_boundary(&format!("wss[{k}]"), face)?;
        }
        self.probes.clear();
        for (k, p) in self.params.probe.iter().enumerate() {
            let row = s.point_row(p.x).ok_or_else(|| {
                FluidError::parameter(
                    &format!("probe[{k}].x"),
                    format!("{:?} lies outside the fluid mesh", p.x),
                )
            })?;
            self.probes.push((p.name.clone(), row));
        }
        if let Some(g) = &self.params.gorlin {
            if !self.probes.iter().any(|(n, _)| *n == g.upstream) {
                return Err(FluidError::parameter(
                    "gorlin.upstream",
                    format!("`{}` is not one of the probes", g.upstream),
                )
                .into());
            }
            s.check_boundary("gorlin.flow", &g.flow)?;
            if g.normal.iter().all(|&c| c == 0.0) || g.normal.iter().any(|c| !c.is_finite()) {
                return Err(
                    FluidError::parameter("gorlin.normal", "a finite, non-zero normal").into(),
                );
            }
        }
        self.planes.clear();
        for (k, p) in self.params.plane.iter().enumerate() {
            let plane = Plane {
                origin: p.origin,
                normal: p.normal,
                half_width: p.half_width,
                samples: p.samples,
            };
            let sampler = PlaneSampler::new(&mut s, plane).map_err(|e| match e {
                FluidError::Parameter { field, detail } => {
                    FluidError::parameter(&field.replace("plane", &format!("plane[{k}]")), detail)
                }
                e => e,
            })?;
            self.planes.push((p.name.clone(), sampler, None));
        }
        self.accepted = Some(s.save());
        self.solver = Some(s);
        Ok(decl)
    }
}
