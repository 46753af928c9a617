//! The transport benchmark (`valsalva bench transport`).
//!
//! One *coupling round* is what the coupler does with a participant in one coupling
//! iteration: write the participant's input field (n f64) into the link, send `Iterate`, the
//! participant reads the input and writes its output field (n f64), answers `Iterated`, the
//! coupler reads the output. Measured three ways in one run, for several n:
//! - **iceoryx2**: the real thing — the peer process runs the real participant loop over the
//!   real iceoryx2 endpoint with an echo subsolver (output = input, one pass); every array is
//!   written and read in place in shared memory;
//! - **socket**: the same bytes over a Unix-domain stream socket (what socket-based couplers such
//!   as preCICE do): the coupler copies into a send buffer, the kernel copies twice per
//!   direction, the peer echoes from its receive buffer into its send buffer;
//! - **memcpy**: one copy of n f64 in this process, the physical reference.
//!
//! Round trips are timed one by one; the table gives the median (p50) and the 90th percentile.

use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use protocol::ipc::{IpcNode, IpcOptions, Side};
use protocol::message::{
    self, Configure, Down, FieldDecl, FieldSpec, PROTOCOL_VERSION, Quantity, StepInfo, TimeLevel,
    Up,
};
use protocol::participant::{self, LoopOptions};
use protocol::{Endpoint, FieldHeader, GenAlpha, Inputs, Outputs, SolverResult, Subsolver};
use serde::Serialize;

/// Sizes measured, in f64.
pub const SIZES: &[usize] = &[1_000, 100_000, 1_000_000, 3_000_000];

/// One row of the table.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    /// f64 per direction.
    pub n: usize,
    /// One memcpy of n f64, p50, µs.
    pub memcpy_us: f64,
    /// iceoryx2 coupling round, p50 and p90, µs.
    pub iceoryx2_p50_us: f64,
    /// p90.
    pub iceoryx2_p90_us: f64,
    /// Unix socket round, p50 and p90, µs.
    pub socket_p50_us: f64,
    /// p90.
    pub socket_p90_us: f64,
    /// socket p50 / iceoryx2 p50.
    pub speedup: f64,
    /// Bytes moved per round (both directions) / iceoryx2 p50, GB/s.
    pub iceoryx2_gb_per_s: f64,
    /// Raw transport round (fill in place, read in place), iceoryx2 p50, µs.
    pub raw_iceoryx2_p50_us: f64,
    /// The same over the socket, p50, µs.
    pub raw_socket_p50_us: f64,
    /// raw socket / raw iceoryx2.
    pub raw_speedup: f64,
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Echo: the output is the input (one pass over both, in place).
struct Echo;

impl Subsolver for Echo {
    fn initialize(&mut self, cfg: &Configure) -> SolverResult<Vec<FieldDecl>> {
        let n: usize = cfg.params_toml.trim().trim_start_matches("n = ").parse()?;
        Ok(vec![
            FieldDecl {
                name: "x".into(),
                len: Some(n),
                follows: None,
            },
            FieldDecl {
                name: "y".into(),
                len: Some(n),
                follows: None,
            },
        ])
    }
    fn initial_outputs(&mut self, o: &mut Outputs<'_, '_>) -> SolverResult<()> {
        o.at(0).fill(0.0);
        Ok(())
    }
    fn solve(
        &mut self,
        _: &StepInfo,
        _: u32,
        i: &Inputs<'_>,
        o: &mut Outputs<'_, '_>,
    ) -> SolverResult<()> {
        o.at(0).copy_from_slice(i.at(0));
        Ok(())
    }
    fn accept(&mut self, _: &StepInfo) -> SolverResult<Vec<Quantity>> {
        Ok(Vec::new())
    }
    fn write_checkpoint(&mut self) -> SolverResult<Vec<u8>> {
        Ok(Vec::new())
    }
    fn read_checkpoint(&mut self, _: &[u8]) -> SolverResult<()> {
        Ok(())
    }
}

fn call(ep: &mut dyn Endpoint, msg: &Down) -> Result<Up, String> {
    ep.send(&message::encode(msg)).map_err(|e| e.to_string())?;
    match ep
        .recv(Duration::from_secs(30))
        .map_err(|e| e.to_string())?
    {
        Some(b) => message::decode(&b).map_err(|e| e.to_string()),
        None => Err("the bench peer did not answer".into()),
    }
}

fn alive() -> bool {
    true
}

/// Waits until the peer process has subscribed to everything `ep` publishes.
fn wait_connected(ep: &impl Endpoint, child: &mut std::process::Child) -> Result<(), String> {
    let t0 = Instant::now();
    while !ep.connected() {
        if t0.elapsed() > Duration::from_secs(10) {
            let _ = child.kill();
            let _ = child.wait();
            return Err("bench peer never connected".into());
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(())
}

/// A fresh run id for a bench of `n` values, and the coupler's end of its link to the peer.
fn coupler_link(
    tag: &str,
    n: usize,
) -> Result<(String, PathBuf, protocol::ipc::IpcEndpoint), String> {
    let run = format!(
        "{tag}{:x}",
        std::process::id() as u64 * 1000 + n as u64 % 1000
    );
    let root = protocol::ipc::default_root();
    let node =
        IpcNode::new(&run, &root, "coupler", IpcOptions::default()).map_err(|e| e.to_string())?;
    let ep = node
        .link("peer", Side::Coupler)
        .map_err(|e| e.to_string())?;
    Ok((run, root, ep))
}

fn bench_ipc(n: usize, rounds: usize) -> Result<Vec<f64>, String> {
    let (run, root, mut ep) = coupler_link("bench", n)?;
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let times = {
        let mut child = Command::new(exe)
            .args(["bench-peer", "ipc", &run])
            .stdin(Stdio::null())
            .spawn()
            .map_err(|e| e.to_string())?;
        wait_connected(&ep, &mut child)?;
        let alpha = GenAlpha::from_rho_inf(1.0);
        let mut go = || -> Result<Vec<f64>, String> {
            let mut hello = call(
                &mut ep,
                &Down::Handshake {
                    version: PROTOCOL_VERSION,
                    run_id: run.clone(),
                    participant: "peer".into(),
                },
            );
            while hello.is_err() {
                hello = call(
                    &mut ep,
                    &Down::Handshake {
                        version: PROTOCOL_VERSION,
                        run_id: run.clone(),
                        participant: "peer".into(),
                    },
                );
            }
            let cfg = Configure {
                participant: "peer".into(),
                kind: "echo".into(),
                params_toml: format!("n = {n}"),
                case_dir: ".".into(),
                out_dir: ".".into(),
                inputs: vec!["x".into()],
                outputs: vec!["y".into()],
                dt: 1.0,
                steps: 1,
                alpha,
                multiplier: None,
                resume: false,
            };
            call(&mut ep, &Down::Configure(Box::new(cfg)))?;
            let x = FieldSpec {
                id: 0,
                name: "x".into(),
                len: n,
            };
            let y = FieldSpec {
                id: 1,
                name: "y".into(),
                len: n,
            };
            ep.open_fields(std::slice::from_ref(&x), std::slice::from_ref(&y))
                .map_err(|e| e.to_string())?;
            call(
                &mut ep,
                &Down::OpenFields {
                    publish: vec![y],
                    subscribe: vec![x],
                },
            )?;
            while !ep.connected() {
                std::thread::sleep(Duration::from_micros(50));
            }
            ep.read_field(1, &mut |_, _| {})
                .map_err(|e| e.to_string())?;
            let info = StepInfo {
                step: 0,
                t: 0.0,
                dt: 1.0,
                alpha,
            };
            call(&mut ep, &Down::BeginStep(info))?;
            let value: Vec<f64> = (0..n).map(|i| i as f64).collect();
            let mut raw = vec![0.0; n];
            let mut times = Vec::with_capacity(rounds);
            for k in 0..rounds + 5 {
                let t = Instant::now();
                let h = FieldHeader::new(0, 0, k as u32 + 1, TimeLevel::AlphaF, 0.5);
                ep.write_field(0, h, &mut |out| out.copy_from_slice(&value))
                    .map_err(|e| e.to_string())?;
                match call(
                    &mut ep,
                    &Down::Iterate {
                        step: 0,
                        iteration: k as u32 + 1,
                        fresh: vec![0],
                    },
                )? {
                    Up::Iterated { .. } => {}
                    u => return Err(format!("bench peer: {u:?}")),
                }
                ep.read_field(1, &mut |_, y| raw.copy_from_slice(y))
                    .map_err(|e| e.to_string())?;
                if k >= 5 {
                    times.push(t.elapsed().as_secs_f64() * 1e6);
                }
            }
            if raw[n - 1] != (n - 1) as f64 {
                return Err("the echo came back wrong".into());
            }
            call(&mut ep, &Down::AcceptStep { step: 0 })?;
            call(&mut ep, &Down::Shutdown)?;
            Ok(times)
        };
        let r = go();
        let _ = child.wait();
        r?
    };
    // Our ports, services and node first: iceoryx2 removes their files as they drop, and
    // finding them already purged it warns ("The static storage was already removed").
    drop(ep);
    protocol::ipc::purge_run(&run, &root);
    Ok(times)
}

/// Producer fill and consumer read, the same on both transports: the producer computes its n
/// values straight into the buffer it hands over, the consumer sums them where they lie.
fn fill(out: &mut [f64], k: usize) {
    out.fill(k as f64);
    out[0] = 0.5;
}

/// A sum with eight accumulators (vectorizes; a plain fold is latency-bound).
fn consume(x: &[f64]) -> f64 {
    let mut acc = [0.0; 8];
    let chunks = x.chunks_exact(8);
    let rest: f64 = chunks.remainder().iter().sum();
    for c in chunks {
        for j in 0..8 {
            acc[j] += c[j];
        }
    }
    acc.iter().sum::<f64>() + rest
}

/// Raw transport round trip over iceoryx2: fill in place, publish, the peer sums in place and
/// answers with a field it fills in place, which we sum in place.
fn bench_ipc_raw(n: usize, rounds: usize) -> Result<Vec<f64>, String> {
    let (run, root, mut ep) = coupler_link("braw", n)?;
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let times = {
        let x = FieldSpec {
            id: 0,
            name: "x".into(),
            len: n,
        };
        let y = FieldSpec {
            id: 1,
            name: "y".into(),
            len: n,
        };
        ep.open_fields(std::slice::from_ref(&x), std::slice::from_ref(&y))
            .map_err(|e| e.to_string())?;
        let mut child = Command::new(exe)
            .args([
                "bench-peer",
                "ipc-raw",
                &run,
                &n.to_string(),
                &(rounds + 5).to_string(),
            ])
            .stdin(Stdio::null())
            .spawn()
            .map_err(|e| e.to_string())?;
        wait_connected(&ep, &mut child)?;
        std::thread::sleep(Duration::from_millis(20));
        let mut times = Vec::with_capacity(rounds);
        let mut check = 0.0;
        for k in 0..rounds + 5 {
            let t = Instant::now();
            let h = FieldHeader::new(0, 0, k as u32, TimeLevel::AlphaF, 0.0);
            ep.write_field(0, h, &mut |out| fill(out, k))
                .map_err(|e| e.to_string())?;
            ep.send(&[1]).map_err(|e| e.to_string())?;
            if ep
                .recv(Duration::from_secs(30))
                .map_err(|e| e.to_string())?
                .is_none()
            {
                return Err("raw bench peer did not answer".into());
            }
            ep.read_field(1, &mut |_, y| check = consume(y))
                .map_err(|e| e.to_string())?;
            if k >= 5 {
                times.push(t.elapsed().as_secs_f64() * 1e6);
            }
        }
        let _ = child.wait();
        let k = (rounds + 4) as f64;
        if check != k * (n as f64 - 1.0) + 0.5 {
            return Err(format!("raw echo checksum {check} is wrong"));
        }
        times
    };
    drop(ep);
    protocol::ipc::purge_run(&run, &root);
    Ok(times)
}

/// The same over a Unix socket: fill the send buffer, write; the peer reads, sums, fills its
/// send buffer, writes; we read and sum.
fn bench_socket_raw(n: usize, rounds: usize) -> Result<Vec<f64>, String> {
    socket_rounds(n, rounds, "socket-raw")
}

fn bench_socket(n: usize, rounds: usize) -> Result<Vec<f64>, String> {
    socket_rounds(n, rounds, "socket")
}

fn socket_rounds(n: usize, rounds: usize, mode: &str) -> Result<Vec<f64>, String> {
    let raw_mode = mode == "socket-raw";
    let path = std::env::temp_dir().join(format!("valsalva-bench-{}.sock", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let listener = UnixListener::bind(&path).map_err(|e| e.to_string())?;
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let mut child = Command::new(exe)
        .args([
            "bench-peer",
            mode,
            &path.display().to_string(),
            &n.to_string(),
            &(rounds + 5).to_string(),
        ])
        .spawn()
        .map_err(|e| e.to_string())?;
    let (mut s, _) = listener.accept().map_err(|e| e.to_string())?;
    let value: Vec<f64> = (0..n).map(|i| i as f64).collect();
    let mut raw = vec![0.0; n];
    let mut buf = vec![0u8; 8 * n];
    let mut times = Vec::with_capacity(rounds);
    let mut check = 0.0;
    for k in 0..rounds + 5 {
        let t = Instant::now();
        if raw_mode {
            fill(as_f64_mut(&mut buf), k);
            s.write_all(&buf).map_err(|e| e.to_string())?;
            s.read_exact(&mut buf).map_err(|e| e.to_string())?;
            check = consume(as_f64_mut(&mut buf));
        } else {
            // The coupler's own arrays are copied into and out of the socket's buffers.
            as_f64_mut(&mut buf).copy_from_slice(&value);
            s.write_all(&buf).map_err(|e| e.to_string())?;
            s.read_exact(&mut buf).map_err(|e| e.to_string())?;
            raw.copy_from_slice(as_f64_mut(&mut buf));
        }
        if k >= 5 {
            times.push(t.elapsed().as_secs_f64() * 1e6);
        }
    }
    let _ = child.wait();
    let _ = std::fs::remove_file(&path);
    let ok = if raw_mode {
        let k = (rounds + 4) as f64;
        check == k * (n as f64 - 1.0) + 0.5
    } else {
        raw[n - 1] == (n - 1) as f64
    };
    if !ok {
        return Err("the socket echo came back wrong".into());
    }
    Ok(times)
}

/// A byte buffer of whole f64 seen as f64 (Vec<u8> from `vec!` is 8-aligned in practice; checked).
fn as_f64_mut(b: &mut [u8]) -> &mut [f64] {
    assert_eq!(
        b.as_ptr() as usize % std::mem::align_of::<f64>(),
        0,
        "buffer alignment"
    );
    // SAFETY: aligned (checked), length a multiple of 8, every bit pattern is a valid f64.
    unsafe { std::slice::from_raw_parts_mut(b.as_mut_ptr().cast::<f64>(), b.len() / 8) }
}

fn bench_memcpy(n: usize, rounds: usize) -> f64 {
    let src: Vec<f64> = (0..n).map(|i| i as f64).collect();
    let mut dst = vec![0.0; n];
    let mut t: Vec<f64> = (0..rounds.max(20))
        .map(|_| {
            let t0 = Instant::now();
            dst.copy_from_slice(std::hint::black_box(&src));
            std::hint::black_box(&mut dst);
            t0.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    percentile(&mut t, 0.5)
}

/// Measures every size.
///
/// # Errors
/// A peer that fails.
pub fn transport(rounds: usize) -> Result<Vec<Row>, String> {
    let mut rows = Vec::new();
    for &n in SIZES {
        let r = if n >= 1_000_000 {
            rounds.clamp(10, 50)
        } else {
            rounds
        };
        let mut ipc = bench_ipc(n, r)?;
        let mut sock = bench_socket(n, r)?;
        let memcpy = bench_memcpy(n, r);
        let mut raw_ipc = bench_ipc_raw(n, r)?;
        let mut raw_sock = bench_socket_raw(n, r)?;
        let (ri, rs) = (
            percentile(&mut raw_ipc, 0.5),
            percentile(&mut raw_sock, 0.5),
        );
        let (i50, i90) = (percentile(&mut ipc, 0.5), percentile(&mut ipc, 0.9));
        let (s50, s90) = (percentile(&mut sock, 0.5), percentile(&mut sock, 0.9));
        rows.push(Row {
            n,
            memcpy_us: memcpy,
            iceoryx2_p50_us: i50,
            iceoryx2_p90_us: i90,
            socket_p50_us: s50,
            socket_p90_us: s90,
            speedup: s50 / i50,
            iceoryx2_gb_per_s: 16.0 * n as f64 / (i50 * 1e3),
            raw_iceoryx2_p50_us: ri,
            raw_socket_p50_us: rs,
            raw_speedup: rs / ri,
        });
    }
    Ok(rows)
}

/// `valsalva bench`.
/// `valsalva bench transport`: the table, or JSON.
pub fn main(json: bool, rounds: usize) -> ExitCode {
    match transport(rounds) {
        Ok(rows) => {
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&rows).unwrap_or_default()
                );
            } else {
                println!(
                    "transport round trip = producer fills n f64 in place → consumer reads them → reply likewise (p50, µs)"
                );
                println!(
                    "{:>10} {:>12} {:>12} {:>12} {:>9}",
                    "n (f64)", "memcpy", "iceoryx2", "unix socket", "speedup"
                );
                for r in &rows {
                    println!(
                        "{:>10} {:>12.1} {:>12.1} {:>12.1} {:>8.1}×",
                        r.n, r.memcpy_us, r.raw_iceoryx2_p50_us, r.raw_socket_p50_us, r.raw_speedup
                    );
                }
                println!();
                println!(
                    "coupling round = coupler copies its n f64 in → participant loop echoes n f64 → coupler copies out (p50 [p90], µs)"
                );
                println!(
                    "{:>10} {:>12} {:>22} {:>22} {:>9} {:>10}",
                    "n (f64)", "memcpy", "iceoryx2", "unix socket", "speedup", "GB/s"
                );
                for r in rows {
                    println!(
                        "{:>10} {:>12.1} {:>12.1} [{:>7.1}] {:>12.1} [{:>7.1}] {:>8.1}× {:>10.2}",
                        r.n,
                        r.memcpy_us,
                        r.iceoryx2_p50_us,
                        r.iceoryx2_p90_us,
                        r.socket_p50_us,
                        r.socket_p90_us,
                        r.speedup,
                        r.iceoryx2_gb_per_s
                    );
                }
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("valsalva bench: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The peer process: `bench-peer ipc RUN` or `bench-peer socket PATH N ROUNDS`.
pub fn peer(args: &[String]) -> ExitCode {
    let r = match args.first().map(String::as_str) {
        Some("ipc") if args.len() == 2 => (|| -> Result<(), String> {
            let node = IpcNode::new(&args[1], &protocol::ipc::default_root(), "peer", IpcOptions::default()).map_err(|e| e.to_string())?;
            let mut ep = node.link("peer", Side::Participant).map_err(|e| e.to_string())?;
            let opts = LoopOptions { run_id: args[1].clone(), participant: "peer".into(), timeout: Duration::from_secs(60), coupler_alive: alive };
            let mut factory = |_: &Configure| -> SolverResult<Box<dyn Subsolver>> { Ok(Box::new(Echo)) };
            participant::run(&mut ep, opts, &mut factory).map(|_| ()).map_err(|e| e.to_string())
        })(),
        Some(mode @ ("socket" | "socket-raw")) if args.len() == 4 => (|| -> Result<(), String> {
            let n: usize = args[2].parse().map_err(|_| "bad n")?;
            let rounds: usize = args[3].parse().map_err(|_| "bad rounds")?;
            let mut s = UnixStream::connect(PathBuf::from(&args[1])).map_err(|e| e.to_string())?;
            let (mut inbuf, mut outbuf) = (vec![0u8; 8 * n], vec![0u8; 8 * n]);
            for k in 0..rounds {
                s.read_exact(&mut inbuf).map_err(|e| e.to_string())?;
                if mode == "socket-raw" {
                    let sum = consume(as_f64_mut(&mut inbuf));
                    std::hint::black_box(sum);
                    fill(as_f64_mut(&mut outbuf), k);
                } else {
                    outbuf.copy_from_slice(&inbuf);
                }
                s.write_all(&outbuf).map_err(|e| e.to_string())?;
            }
            Ok(())
        })(),
        Some("ipc-raw") if args.len() == 4 => (|| -> Result<(), String> {
            let n: usize = args[2].parse().map_err(|_| "bad n")?;
            let rounds: usize = args[3].parse().map_err(|_| "bad rounds")?;
            let node = IpcNode::new(&args[1], &protocol::ipc::default_root(), "peer", IpcOptions::default()).map_err(|e| e.to_string())?;
            let mut ep = node.link("peer", Side::Participant).map_err(|e| e.to_string())?;
            let x = FieldSpec { id: 0, name: "x".into(), len: n };
            let y = FieldSpec { id: 1, name: "y".into(), len: n };
            ep.open_fields(std::slice::from_ref(&y), std::slice::from_ref(&x)).map_err(|e| e.to_string())?;
            for k in 0..rounds {
                if ep.recv(Duration::from_secs(30)).map_err(|e| e.to_string())?.is_none() {
                    return Err("no request".into());
                }
                let mut sum = 0.0;
                ep.read_field(0, &mut |_, x| sum = consume(x)).map_err(|e| e.to_string())?;
                std::hint::black_box(sum);
                let h = FieldHeader::new(1, 0, k as u32, TimeLevel::AlphaF, 0.0);
                ep.write_field(1, h, &mut |out| fill(out, k)).map_err(|e| e.to_string())?;
                ep.send(&[2]).map_err(|e| e.to_string())?;
            }
            Ok(())
        })(),
        _ => Err("usage: valsalva bench-peer ipc RUN | ipc-raw RUN N ROUNDS | socket[-raw] PATH N ROUNDS".into()),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bench-peer: {e}");
            ExitCode::FAILURE
        }
    }
}
