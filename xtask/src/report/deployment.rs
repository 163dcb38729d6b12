//! The report's deployment modes (paper Fig. 4): the station local and live, then a
//! render server with a thin client over loopback and over the emulated links (link.rs).

use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result};
use serde_json::Value;

use super::{num, s, Runner};
use crate::link;

/// One deployment mode's run: the client's report (`None`: not measured, and why).
pub(super) struct Deployment {
    pub(super) name: String,
    pub(super) link: String,
    pub(super) report: Option<Value>,
    pub(super) why_not: Option<String>,
}

/// The station local and live on the visit, then as a render server with a thin client:
/// on loopback, and over the emulated LAN-like and cloud-like links (link.rs; root only).
pub(super) fn deployment(
    r: &mut Runner,
    station: &[&str],
    hid: &Path,
    serial: &Path,
    seed: &str,
) -> Result<Vec<Deployment>> {
    let visit = [s(hid), s(serial)];
    let mut out = Vec::new();
    let mut local: Vec<&str> = station.to_vec();
    local.extend(["--realtime", "--replay", visit[0], visit[1], "--headless", "--json"]);
    let v = r.json(&local)?;
    out.push(Deployment { name: "local".into(), link: "in process".into(), report: Some(v), why_not: None });

    let ready = std::time::Duration::from_secs(120);
    let client = |target: &str| -> Vec<String> {
        ["station", "--connect", target, "--replay", visit[0], visit[1], "--headless", "--json"]
            .map(String::from)
            .to_vec()
    };
    // Loopback: server and client in this namespace.
    let mut serve: Vec<&str> = station.to_vec();
    serve.extend(["--serve", "127.0.0.1:0", "--sessions", "1"]);
    r.log.push(format!("selvedge {} &", serve.join(" ")).replace(&format!("{}/", r.root.display()), ""));
    let mut cmd = Command::new(&r.bin);
    cmd.args(&serve).current_dir(&r.root);
    let (server, line) = link::spawn_until(cmd, "serving the station on ", ready)?;
    let addr = line
        .rsplit("serving the station on ")
        .next()
        .and_then(|t| t.split_whitespace().next())
        .context("no address")?
        .to_string();
    let args = client(&addr);
    let v = r.json(&args.iter().map(String::as_str).collect::<Vec<_>>())?;
    drop(server);
    out.push(Deployment { name: "thin client".into(), link: "loopback".into(), report: Some(v), why_not: None });

    let root_user = crate::output(&r.root, "id", &["-u"]).map(|u| u.trim() == "0").unwrap_or(false);
    for p in [link::LAN, link::CLOUD] {
        let shape = format!("{} ± {} ms each way, {} Mbit/s", p.delay_ms, p.jitter_ms, p.rate_mbit);
        if !root_user {
            out.push(Deployment {
                name: p.name.into(),
                link: shape,
                report: None,
                why_not: Some("not measured: the emulated links need root (network namespaces)".into()),
            });
            continue;
        }
        let net = link::EmulatedLink::new(&p)?;
        let server_at = format!("{}:7311", link::SERVER_ADDR);
        let mut serve: Vec<&str> = station.to_vec();
        serve.extend(["--serve", &server_at, "--sessions", "1"]);
        let strip = format!("{}/", r.root.display());
        r.log.push(format!("ip netns exec {} selvedge {} &", link::SERVER_NS, serve.join(" ")).replace(&strip, ""));
        let mut cmd = net.command(true, &r.bin, &serve);
        cmd.current_dir(&r.root);
        let (server, _) = link::spawn_until(cmd, "serving the station on ", ready)?;
        let (target, _relay) = if net.delay_by == "relay" {
            let exe = std::env::current_exe().context("the xtask executable")?;
            let (d, j) = (p.delay_ms.to_string(), p.jitter_ms.to_string());
            let relay = [
                "link-relay",
                "--listen",
                "127.0.0.1:7312",
                "--to",
                &server_at,
                "--delay-ms",
                &d,
                "--jitter-ms",
                &j,
                "--seed",
                seed,
            ];
            r.log.push(format!("ip netns exec {} cargo xtask {} &", link::CLIENT_NS, relay.join(" ")));
            let (relay, _) = link::spawn_until(net.command(false, &exe, &relay), "relaying", ready)?;
            ("127.0.0.1:7312".to_string(), Some(relay))
        } else {
            (server_at.clone(), None)
        };
        let mut args = vec!["netns".to_string(), "exec".into(), link::CLIENT_NS.into(), s(&r.bin).into()];
        args.extend(client(&target));
        let v = r.json_of("ip", &args.iter().map(String::as_str).collect::<Vec<_>>())?;
        drop(server);
        let shaped =
            format!("{shape} ({}, tbf rate)", if net.delay_by == "netem" { "tc netem" } else { "delay by the relay" });
        out.push(Deployment { name: p.name.into(), link: shaped, report: Some(v), why_not: None });
    }
    Ok(out)
}

/// The deployment table.
pub(super) fn write_deployments(md: &mut String, rows: &[Deployment], size: &str) -> Result<()> {
    writeln!(md, "### Deployment modes\n")?;
    writeln!(
        md,
        "The same visit at its own pace on the host clock, the baked surface on the CPU at {size}². *Local* is the station \
         in one process (input tick → frame complete, the station's own measure); the others are a render server \
         (`station --serve`) and a thin client (`station --connect`) sending the devices' bytes and decoding the PNG \
         frames that come back, measured at the client from an input to the first frame that shows it. The links are two \
         network namespaces joined by a veth pair, rate-limited by `tc tbf`; the delay comes from `tc netem` where the \
         kernel has it, else from a relay in the client's namespace (`cargo xtask link-relay`, this machine: its kernel \
         has no sch_netem).\n"
    )?;
    writeln!(md, "| deployment | link | end to end mean ± std ms | p50 / p99 ms | frame interval mean ± std ms | frames (skipped) |\n|---|---|---|---|---|---|")?;
    for d in rows {
        let Some(v) = &d.report else {
            writeln!(md, "| {} | {} | {} | | | |", d.name, d.link, d.why_not.as_deref().unwrap_or("not measured"))?;
            continue;
        };
        if d.name == "local" {
            let l = &v["latency_ms"]["end_to_end"];
            writeln!(
                md,
                "| {} | {} | {:.1} | {:.1} / {:.1} | {:.1} (work per frame) | {} |",
                d.name,
                d.link,
                num(l, "/mean")?,
                num(l, "/p50")?,
                num(l, "/p99")?,
                num(v, "/frame_ms/mean")?,
                v["frames"]
            )?;
        } else {
            let l = &v["end_to_end_ms"];
            writeln!(
                md,
                "| {} | {} | {:.1} ± {:.1} | {:.1} / {:.1} | {:.1} ± {:.1} | {} ({}) |",
                d.name,
                d.link,
                num(l, "/mean")?,
                num(v, "/end_to_end_std_ms")?,
                num(l, "/p50")?,
                num(l, "/p99")?,
                num(v, "/frame_interval_ms/mean")?,
                num(v, "/frame_interval_std_ms")?,
                v["frames_received"],
                v["frames_skipped"]
            )?;
        }
    }
    Ok(())
}
