//! The coupling scheme of one time window (preCICE's implicit coupling scheme): every
//! participant predicts, then coupling iterations k = 1, 2, … in the case's order — serial
//! (Gauss–Seidel: one after the other, each with the newest data) or parallel (Jacobi: all at
//! once with the data of iteration k) — until every convergence measure holds (at least
//! `min_iterations`, at most `max_iterations`), each acceleration group updating the values it
//! sends back between iterations. Then the multiplier update and the acceptance of the step.
//! The accelerated fields start a window from the last one's values, or with
//! `coupling.extrapolation = 1` from their linear extrapolation 2xⁿ − xⁿ⁻¹.
//!
//! A window that reaches `max_iterations` without converging ends the run with an error that
//! names the step and each failing field's history, unless the case says
//! `on_max_iterations = "continue"`: then it is accepted and listed in summary.json.

use std::time::Instant;

use protocol::message::{Down, StepInfo, Up};

use crate::CouplerError;
use crate::case::{OnMax, Scheme};
use crate::fields;
use crate::output::StepRecord;
use crate::run::{Engine, trace};

impl Engine<'_> {
    /// One time window: prediction, coupling iterations, multiplier update, acceptance.
    ///
    /// # Errors
    /// A participant's failure, divergence, or (by default) a window that does not converge.
    pub(crate) fn step(&mut self, info: &StepInfo) -> Result<StepRecord, CouplerError> {
        let t_step = Instant::now();
        self.peers.broadcast(
            &Down::BeginStep(*info),
            &format!("step {} (predict)", info.step),
        )?;
        for i in 0..self.peers.len() {
            match self.peers.wait(i)? {
                Up::Predicted => {}
                u => return Err(self.peers.unexpected(i, &u, "Predicted")),
            }
        }
        let extrapolate = self.case.coupling.extrapolation == 1;
        for f in self.fields.iter_mut().filter(|f| f.group.is_some()) {
            f.start_window(extrapolate, info.step == 0);
        }
        let mut rec = self.iterate(info)?;
        if !rec.converged {
            let c = &self.case.coupling;
            if c.on_max_iterations == OnMax::Fail {
                return Err(CouplerError::NotConverged {
                    step: info.step,
                    max: c.max_iterations,
                    detail: self.measures.failing(),
                });
            }
            self.summary.unconverged_steps += 1;
            self.summary.unconverged.push(info.step);
        }
        self.update_multiplier(info)?;
        self.accept(info)?;
        rec.seconds = t_step.elapsed().as_secs_f64();
        Ok(rec)
    }

    /// The coupling iterations of a window.
    fn iterate(&mut self, info: &StepInfo) -> Result<StepRecord, CouplerError> {
        let c = &self.case.coupling;
        let order = self.case.order();
        let mut rec = StepRecord {
            step: info.step,
            time: info.t_end(),
            ..Default::default()
        };
        self.measures.start_window();
        for k in 1..=c.max_iterations {
            match c.scheme {
                Scheme::Serial => {
                    for &i in &order {
                        self.start_iteration(i, info, k)?;
                        self.finish_iteration(i, info, k)?;
                    }
                }
                Scheme::Parallel => {
                    for i in 0..self.peers.len() {
                        self.start_iteration(i, info, k)?;
                    }
                    for i in 0..self.peers.len() {
                        self.finish_iteration(i, info, k)?;
                    }
                }
            }
            let t0 = Instant::now();
            let all = self
                .measures
                .evaluate(&self.fields, info.step, k, &mut rec.residuals)?;
            // The previous output, against which an ungrouped field's change is measured
            // (an accelerated field's is measured against the value sent, [`Field::change`]).
            for fl in &mut self.fields {
                if fl.producer != crate::case::Producer::Coupler && fl.group.is_none() {
                    fl.prev_raw.copy_from_slice(&fl.raw);
                }
            }
            rec.iterations = k;
            if trace() {
                eprintln!(
                    "trace: step {} iteration {k}: {:?}",
                    info.step, rec.residuals
                );
            }
            let done = (all && k >= c.min_iterations) || k == c.max_iterations;
            for g in &mut self.groups {
                g.iterate(&mut self.fields, k, done);
            }
            self.summary.coupler.compute += t0.elapsed().as_secs_f64();
            if done {
                for fl in &mut self.fields {
                    if fl.group.is_none() {
                        fl.consumed.copy_from_slice(&fl.value);
                    }
                }
                rec.converged = all;
                break;
            }
        }
        Ok(rec)
    }

    /// Writes the changed inputs of participant `i` and asks it for iteration `k`.
    fn start_iteration(&mut self, i: usize, info: &StepInfo, k: u32) -> Result<(), CouplerError> {
        let fresh =
            fields::write_inputs(&mut self.peers, &self.fields, &mut self.sent[i], i, info, k)?;
        self.peers.send(
            i,
            &Down::Iterate {
                step: info.step,
                iteration: k,
                fresh,
            },
            format!("step {}, coupling iteration {k} (solve)", info.step),
        )
    }

    /// Waits for participant `i`'s iteration `k` and reads its outputs (refusing NaN); the
    /// outputs of fields outside acceleration groups go straight to their readers.
    fn finish_iteration(&mut self, i: usize, info: &StepInfo, k: u32) -> Result<(), CouplerError> {
        match self.peers.wait(i)? {
            Up::Iterated { step, iteration } if step == info.step && iteration == k => {}
            u => return Err(self.peers.unexpected(i, &u, "Iterated")),
        }
        for f in self.peers.list[i].outputs.clone() {
            fields::read_output(&mut self.peers, &mut self.fields, i, f, info.step, k)?;
            if let Some(j) = self.fields[f].raw.iter().position(|x| !x.is_finite()) {
                return Err(CouplerError::Diverged {
                    step: info.step,
                    iteration: k,
                    detail: format!(
                        "`{}` wrote {} at index {j} of field `{}`",
                        self.peers.list[i].name, self.fields[f].raw[j], self.fields[f].name
                    ),
                });
            }
            let fl = &mut self.fields[f];
            if fl.group.is_none() {
                fl.value.copy_from_slice(&fl.raw);
                fl.version += 1;
            }
        }
        Ok(())
    }

    /// Every participant advances its state to n + 1 and reports its quantities.
    fn accept(&mut self, info: &StepInfo) -> Result<(), CouplerError> {
        self.peers.broadcast(
            &Down::AcceptStep { step: info.step },
            &format!("step {} (accept)", info.step),
        )?;
        for i in 0..self.peers.len() {
            match self.peers.wait(i)? {
                Up::Accepted {
                    step,
                    quantities,
                    timings,
                } if step == info.step => {
                    let name = self.peers.list[i].name.clone();
                    let s = &mut self.peers.list[i].summary;
                    s.timings = timings;
                    for q in quantities {
                        // A quantity first reported after step 0 (e.g. by a newer participant
                        // after `--resume`) is NaN before: every series is aligned with the steps.
                        self.summary
                            .series
                            .entry(format!("{name}.{}", q.name))
                            .or_insert_with(|| vec![f64::NAN; step as usize])
                            .push(q.value);
                        s.quantities.insert(q.name, q.value);
                    }
                }
                u => return Err(self.peers.unexpected(i, &u, "Accepted")),
            }
        }
        Ok(())
    }
}
