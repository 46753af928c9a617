//! `shell-proc`: started by `valsalva run`; see the library docs.
//!
//! `shell-proc verify [CHECK…] [--quick] [--json]` runs the shell's verification checks
//! standalone (all by default; `valsalva verify shell-*` calls it).
fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("verify") {
        return shell_proc::verify::main(&args[2..]);
    }
    protocol::process::main("shell-proc", &mut shell_proc::build)
}
