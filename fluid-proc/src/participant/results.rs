//! The fluid participant's result files: `fluid.h5`/`.xdmf` (velocity and pressure on the
//! volume, 2 samples per element edge, moved with the mesh when the wall moves),
//! `fluid_wss.h5` (the wall shear stress on the `wss` faces) and `fluid_plane_<name>.h5` (the
//! velocity on each plane's grid), and putting them back to a checkpoint on resume.

use iga::output::{Tessellation, XdmfWriter};

use super::FluidParticipant;
use crate::FluidError;

impl FluidParticipant {
    /// The sample points of `fluid.h5` (2 per element edge) and their reference positions.
    pub(super) fn volume_tessellation(&self) -> (Tessellation, Vec<f64>) {
        Tessellation::volume_with_geometry(self.solver.as_ref().expect("initialized").mesh(), 2)
    }

    /// The sample points of `fluid_wss.h5` on the `wss` faces and their positions.
    pub(super) fn wss_tessellation(&self) -> Result<(Tessellation, Vec<f64>), FluidError> {
        let s = self.solver.as_ref().expect("initialized");
        let (mut surfaces, mut numbering) = (Vec::new(), Vec::new());
        for face in &self.params.wss {
            let (sf, nb) = s.mesh().boundary_surfaces(face)?;
            surfaces.extend(sf);
            numbering.extend(nb);
        }
        let tess = Tessellation::surface(&surfaces, &numbering, 2);
        let (pts, _) = s.mesh().global_points();
        let geom = tess.sample_points(&pts);
        Ok((tess, geom))
    }

    /// Puts the result files back to the checkpoint at time `t` (a resumed run): the output
    /// times after it, written by the run that stopped, are dropped; the next writes append.
    pub(super) fn reopen_results(&mut self, t: f64) -> Result<(), FluidError> {
        if let Some(w) = XdmfWriter::reopen(&self.out_dir, "fluid", t)? {
            self.writer = Some((self.volume_tessellation().0, w));
        }
        if !self.params.wss.is_empty()
            && let Some(w) = XdmfWriter::reopen(&self.out_dir, "fluid_wss", t)?
        {
            self.wss_writer = Some((self.wss_tessellation()?.0, w));
        }
        for (name, _, writer) in &mut self.planes {
            *writer = XdmfWriter::reopen(&self.out_dir, &format!("fluid_plane_{name}"), t)?;
        }
        Ok(())
    }

    pub(super) fn write_results(&mut self, t: f64) -> Result<(), FluidError> {
        let s = self.solver.as_ref().expect("initialized");
        if self.writer.is_none() {
            let (tess, geom) = self.volume_tessellation();
            let w = XdmfWriter::create(&self.out_dir, "fluid", &tess, &geom)?;
            self.writer = Some((tess, w));
        }
        let st = s.state();
        let u: Vec<f64> = st.chunks(4).flat_map(|c| [c[0], c[1], c[2]]).collect();
        let p: Vec<f64> = st.chunks(4).map(|c| c[3]).collect();
        let (tess, w) = self.writer.as_mut().expect("created");
        let (mut us, mut ps) = (Vec::new(), Vec::new());
        tess.sample(&u, 3, &mut us);
        tess.sample(&p, 1, &mut ps);
        let moved = self.wall.as_ref().map(|_| {
            let (x, _) = s.mesh().global_points();
            tess.sample_points(&x)
        });
        w.write_step(
            t,
            moved.as_deref(),
            &[("velocity", 3, &us), ("pressure", 1, &ps)],
        )?;
        // Wall shear stress on the named faces (their sum where faces share control points
        // would double count: each face's projection is kept where it is non-zero).
        if !self.params.wss.is_empty() {
            if self.wss_writer.is_none() {
                let (tess, geom) = self.wss_tessellation()?;
                let w = XdmfWriter::create(&self.out_dir, "fluid_wss", &tess, &geom)?;
                self.wss_writer = Some((tess, w));
            }
            let mut tau = vec![0.0; 3 * s.mesh().num_global()];
            for face in &self.params.wss {
                let tf = s.wall_shear_stress_of(face, st)?;
                for (a, b) in tau.chunks_mut(3).zip(tf.chunks(3)) {
                    if b.iter().any(|v| *v != 0.0) {
                        a.copy_from_slice(b);
                    }
                }
            }
            let (tess, w) = self.wss_writer.as_mut().expect("created");
            let mut ts = Vec::new();
            tess.sample(&tau, 3, &mut ts);
            let mag: Vec<f64> = ts
                .chunks(3)
                .map(|c| c.iter().map(|v| v * v).sum::<f64>().sqrt())
                .collect();
            w.write_step(t, None, &[("wss", 3, &ts), ("wss_magnitude", 1, &mag)])?;
        }
        for (name, sampler, writer) in &mut self.planes {
            if writer.is_none() {
                let geom: Vec<f64> = sampler.points().iter().flatten().copied().collect();
                *writer = Some(XdmfWriter::create(
                    &self.out_dir,
                    &format!("fluid_plane_{name}"),
                    sampler.tessellation(),
                    &geom,
                )?);
            }
            let mut us = Vec::new();
            sampler.tessellation().sample(&u, 3, &mut us);
            writer
                .as_mut()
                .expect("created")
                .write_step(t, None, &[("velocity", 3, &us)])?;
        }
        Ok(())
    }
}
