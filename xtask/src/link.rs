//! Emulated network links for the report's deployment figure (paper Fig. 4): a render
//! server (`selvedge station --serve`) and a thin client (`--connect`) in two network
//! namespaces joined by a veth pair, each end's egress rate-limited by `tc tbf`. The
//! one-way delay and its jitter come from `tc netem` where the kernel has it; this
//! machine's kernel has no `sch_netem` ("Specified qdisc kind is unknown"), so then a
//! userspace relay in the client's namespace (`cargo xtask link-relay`) holds every chunk
//! for the delay, in order, in both directions. Only namespace and loopback addresses
//! are used; everything is torn down when the link is dropped. Needs root.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

/// A link's shape.
#[derive(Debug, Clone, Copy)]
pub struct LinkProfile {
    /// Name in the report.
    pub name: &'static str,
    /// One-way delay, milliseconds.
    pub delay_ms: f64,
    /// Jitter on it (uniform ±), milliseconds.
    pub jitter_ms: f64,
    /// Rate each way, Mbit/s.
    pub rate_mbit: u32,
}

/// A LAN in the building: 0.5 ms ± 0.1 each way, 1 Gbit/s.
pub const LAN: LinkProfile = LinkProfile { name: "LAN-like", delay_ms: 0.5, jitter_ms: 0.1, rate_mbit: 1000 };
/// A render server in a cloud region: 20 ms ± 5 each way, 50 Mbit/s.
pub const CLOUD: LinkProfile = LinkProfile { name: "cloud-like", delay_ms: 20.0, jitter_ms: 5.0, rate_mbit: 50 };

/// The server's namespace.
pub const SERVER_NS: &str = "selvedge-report-srv";
/// The client's namespace.
pub const CLIENT_NS: &str = "selvedge-report-cli";
/// The server's address on the veth (a /30 of its own).
pub const SERVER_ADDR: &str = "10.213.7.1";
const CLIENT_ADDR: &str = "10.213.7.2";

/// Two namespaces joined by a shaped veth pair; removed on drop.
pub struct EmulatedLink {
    /// How the delay is made: "netem" or "relay".
    pub delay_by: &'static str,
}

fn ip(args: &[&str]) -> Result<()> {
    let out = Command::new("ip").args(args).output().context("could not run `ip` (iproute2)")?;
    if !out.status.success() {
        bail!("`ip {}` failed: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim());
    }
    Ok(())
}

fn tc(ns: &str, args: &[&str]) -> std::result::Result<(), String> {
    let out = Command::new("ip")
        .args(["netns", "exec", ns, "tc"])
        .args(args)
        .output()
        .map_err(|e| format!("could not run tc: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(String::from_utf8_lossy(&out.stderr).trim().to_string())
    }
}

impl EmulatedLink {
    /// Builds the namespaces and shapes the veth as `p` says.
    pub fn new(p: &LinkProfile) -> Result<Self> {
        // Leftovers of an interrupted run go first.
        let _ = ip(&["netns", "del", SERVER_NS]);
        let _ = ip(&["netns", "del", CLIENT_NS]);
        let link = EmulatedLink { delay_by: "relay" };
        ip(&["netns", "add", SERVER_NS]).context("creating a network namespace (the report needs root for this)")?;
        ip(&["netns", "add", CLIENT_NS])?;
        ip(&["link", "add", "selv-srv", "type", "veth", "peer", "name", "selv-cli"])?;
        ip(&["link", "set", "selv-srv", "netns", SERVER_NS])?;
        ip(&["link", "set", "selv-cli", "netns", CLIENT_NS])?;
        for (ns, dev, addr) in [(SERVER_NS, "selv-srv", SERVER_ADDR), (CLIENT_NS, "selv-cli", CLIENT_ADDR)] {
            ip(&["-n", ns, "addr", "add", &format!("{addr}/30"), "dev", dev])?;
            ip(&["-n", ns, "link", "set", dev, "up"])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        let rate = format!("{}mbit", p.rate_mbit);
        let (delay, jitter) = (format!("{}ms", p.delay_ms), format!("{}ms", p.jitter_ms));
        let netem = tc(
            SERVER_NS,
            &["qdisc", "add", "dev", "selv-srv", "root", "netem", "delay", &delay, &jitter, "rate", &rate],
        )
        .and_then(|()| {
            tc(
                CLIENT_NS,
                &["qdisc", "add", "dev", "selv-cli", "root", "netem", "delay", &delay, &jitter, "rate", &rate],
            )
        });
        if netem.is_ok() {
            return Ok(EmulatedLink { delay_by: "netem" });
        }
        // The bucket holds 10 ms of the rate (at least 32 KiB): smaller, and the kernel's
        // timer granularity would cap the rate below the one asked for.
        let burst = format!("{}b", (u64::from(p.rate_mbit) * 1250).max(32 * 1024));
        for (ns, dev) in [(SERVER_NS, "selv-srv"), (CLIENT_NS, "selv-cli")] {
            let _ = tc(ns, &["qdisc", "del", "dev", dev, "root"]);
            tc(ns, &["qdisc", "add", "dev", dev, "root", "tbf", "rate", &rate, "burst", &burst, "latency", "100ms"])
                .map_err(|e| anyhow::anyhow!("shaping {dev} with tbf: {e}"))?;
        }
        Ok(link)
    }

    /// `program args` run inside the server's (`server`) or the client's namespace.
    pub fn command(&self, server: bool, program: &Path, args: &[&str]) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", if server { SERVER_NS } else { CLIENT_NS }]).arg(program).args(args);
        c
    }
}

impl Drop for EmulatedLink {
    fn drop(&mut self) {
        // Deleting a namespace removes its end of the veth, and so the pair.
        let _ = ip(&["netns", "del", SERVER_NS]);
        let _ = ip(&["netns", "del", CLIENT_NS]);
    }
}

/// A child process killed when dropped (servers and relays outlive no report).
pub struct Reaped(pub Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `cmd` and waits (up to `timeout`) for a stderr line containing `ready`, which
/// it returns with the process; the rest of its stderr is drained on a thread so it never
/// blocks, its stdout is discarded.
pub fn spawn_until(mut cmd: Command, ready: &str, timeout: Duration) -> Result<(Reaped, String)> {
    let mut child = Reaped(cmd.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().context("starting a process")?);
    let stderr = child.0.stderr.take().context("no stderr")?;
    let (tx, rx) = mpsc::channel::<String>();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(std::result::Result::ok) {
            let _ = tx.send(line);
        }
    });
    let mut seen = Vec::new();
    let line = loop {
        match rx.recv_timeout(timeout) {
            Ok(line) if line.contains(ready) => break line,
            Ok(line) => seen.push(line),
            Err(_) => bail!("did not see {ready:?} within {timeout:?}; it said:\n{}", seen.join("\n")),
        }
    };
    // Keep draining (the receiver dropping only makes the sends fail, quietly).
    std::thread::spawn(move || while rx.recv().is_ok() {});
    Ok((child, line))
}

/// `cargo xtask link-relay --listen ADDR --to ADDR --delay-ms D --jitter-ms J [--seed S]`:
/// forwards TCP connections one after another, holding every chunk D ± J ms each way
/// (released in order, so jitter never reorders a stream). Prints "relaying" on stderr
/// once it listens.
pub fn relay(args: &[String]) -> Result<()> {
    let get = |flag: &str| -> Result<&str> {
        let i = args.iter().position(|a| a == flag).with_context(|| format!("link-relay needs {flag}"))?;
        args.get(i + 1).map(String::as_str).with_context(|| format!("{flag} needs a value"))
    };
    let listen = get("--listen")?;
    let to = get("--to")?.to_string();
    let delay: f64 = get("--delay-ms")?.parse().context("--delay-ms")?;
    let jitter: f64 = get("--jitter-ms")?.parse().context("--jitter-ms")?;
    let seed: u64 = get("--seed").ok().map_or(Ok(1), str::parse).context("--seed")?;
    if !(delay.is_finite() && jitter.is_finite() && delay >= 0.0 && jitter >= 0.0) {
        bail!("--delay-ms {delay} --jitter-ms {jitter}: need finite, non-negative values");
    }
    let listener = TcpListener::bind(listen).with_context(|| format!("link-relay: cannot listen on {listen}"))?;
    eprintln!("relaying {listen} → {to} at {delay} ± {jitter} ms each way");
    for (n, client) in listener.incoming().enumerate() {
        let client = client.context("accepting")?;
        let server = TcpStream::connect(&to).with_context(|| format!("link-relay: cannot reach {to}"))?;
        let _ = client.set_nodelay(true);
        let _ = server.set_nodelay(true);
        let up = pipe(client.try_clone()?, server.try_clone()?, delay, jitter, seed ^ (2 * n as u64));
        let down = pipe(server, client, delay, jitter, seed ^ (2 * n as u64 + 1));
        let _ = up.join();
        let _ = down.join();
    }
    Ok(())
}

/// A small deterministic generator for the jitter (splitmix64).
fn next_unit(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

/// One direction: chunks read from `from` are written to `to` D ± J ms after they came.
fn pipe(mut from: TcpStream, to: TcpStream, delay_ms: f64, jitter_ms: f64, seed: u64) -> std::thread::JoinHandle<()> {
    let (tx, rx) = mpsc::channel::<(Instant, Vec<u8>)>();
    // The relay stands in for a wire: it needs the host clock, and is no part of the
    // station whose replays must be deterministic.
    #[allow(clippy::disallowed_methods)]
    let now = Instant::now;
    std::thread::spawn(move || {
        let mut state = seed;
        let mut last = now();
        let mut buf = vec![0u8; 1 << 16];
        loop {
            match from.read(&mut buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => {
                    let d = (delay_ms + jitter_ms * (2.0 * next_unit(&mut state) - 1.0)).max(0.0);
                    let due = (now() + Duration::from_secs_f64(d / 1e3)).max(last);
                    last = due;
                    if tx.send((due, buf[..n].to_vec())).is_err() {
                        break;
                    }
                }
            }
        }
    });
    std::thread::spawn(move || {
        let mut to = to;
        for (due, bytes) in rx {
            let t = now();
            if due > t {
                std::thread::sleep(due - t);
            }
            if to.write_all(&bytes).is_err() {
                break;
            }
        }
        let _ = to.shutdown(Shutdown::Write);
    })
}
