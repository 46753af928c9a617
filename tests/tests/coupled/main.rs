//! The cross-process tests, one test binary (each binary links the whole workspace: one link
//! instead of eight): real solvers and stubs in separate processes under the coupler.

mod artery;
mod design;
mod faults;
mod fluid;
mod immersed;
mod in_process;
mod restart;
mod shell;
mod stubs_and_schemes;
mod study;
mod verification;
