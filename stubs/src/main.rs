//! `valsalva-stub`: a participant process that plays a role by a stub or verification model
//! (every kind but `solver`; see the library docs). The coupler starts it for every stub
//! participant, so that the solver programs link none of this crate.
fn main() -> std::process::ExitCode {
    protocol::process::main("valsalva-stub", &mut stubs::build)
}
