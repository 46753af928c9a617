//! `artery-proc`: started by `valsalva run`; see the library docs.
//!
//! `artery-proc verify [CHECK…] [--quick] [--json]` runs the artery's verification checks
//! standalone (all by default; `valsalva verify` calls it). `artery-proc prestress …` computes S₀
//! for a case's wall (`valsalva prestress` calls it; see `artery_proc::tool`).
fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().collect();
    match args.get(1).map(String::as_str) {
        Some("verify") => return artery_proc::verify::main(&args[2..]),
        Some("prestress") => return artery_proc::tool::main(&args[2..]),
        _ => {}
    }
    protocol::process::main("artery-proc", &mut artery_proc::build)
}
