//! `selvedge physics solve | modes | simulate` through the real binary on scene and load
//! files written as another program would write them (DESIGN §8), against analytic
//! plate solutions, with the JSON contracts and the errors a user sees.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_selvedge")).args(args).output().expect("run selvedge")
}

fn ok(args: &[&str]) -> serde_json::Value {
    let out = run(args);
    assert!(out.status.success(), "selvedge {} failed:\n{}", args.join(" "), String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.lines().last().expect("a JSON line")).expect("stdout is JSON")
}

fn fails(args: &[&str]) -> String {
    let out = run(args);
    assert!(!out.status.success(), "selvedge {} should fail", args.join(" "));
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// A square plate scene, a × a, with the given edges and an explicit material.
fn plate_scene(dir: &Path, name: &str, edges: [&str; 4], size: [f64; 2]) -> PathBuf {
    let text = format!(
        "format = \"selvedge-scene/1\"\n\n[sheet]\nwidth_m = {}\nheight_m = {}\norigin_m = [0.0, 0.0, 0.0]\n\
         s_axis = [1.0, 0.0, 0.0]\nt_axis = [0.0, 1.0, 0.0]\nband_m = 0.01\n\n[boundary]\ns_min = \"{}\"\n\
         s_max = \"{}\"\nt_min = \"{}\"\nt_max = \"{}\"\n\n[material]\nyoung_modulus_pa = 2.0e8\n\
         poisson_ratio = 0.3\nareal_density_kg_m2 = 0.5\nthickness_m = 1.0e-3\ndamping_ratio = 0.0\n",
        size[0], size[1], edges[0], edges[1], edges[2], edges[3]
    );
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write scene");
    p
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write file");
    p
}

const D: f64 = 2.0e8 * 1e-9 / (12.0 * 0.91);

#[test]
fn solve_matches_plate_theory_and_writes_the_csv_contract() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let ss = plate_scene(d, "ss.toml", ["simply-supported"; 4], [1.0, 1.0]);
    let clamped = plate_scene(d, "cl.toml", ["clamped"; 4], [1.0, 1.0]);
    let point = write(d, "point.toml", "[[point]]\nat_m = [0.5, 0.5]\nforce_n = [0.0, 0.0, 2.0]\n");
    let uniform = write(d, "q.toml", "[[pressure]]\nnormal_pa = 3.0\n");
    let out = d.join("u.csv");
    let cases = [
        (&ss, &point, 0.0116008 * 2.0 / D),
        (&ss, &uniform, 0.00406 * 3.0 / D),
        (&clamped, &uniform, 0.00126 * 3.0 / D),
    ];
    for (scene, load, expect) in cases {
        let j = ok(&["physics", "solve", "--scene", s(scene), "--load", s(load), "--out", s(&out), "--json"]);
        let w = j["max_abs_u_n_m"].as_f64().expect("max_abs_u_n_m");
        assert!((w - expect).abs() < 0.01 * expect, "{}: {w} vs {expect}", scene.display());
        let at = j["at_m"].as_array().expect("at_m");
        assert!(
            (at[0].as_f64().unwrap_or(0.0) - 0.5).abs() < 0.03 && (at[1].as_f64().unwrap_or(0.0) - 0.5).abs() < 0.03
        );
        assert!(j["dofs"].as_u64().is_some_and(|n| n > 1000) && j["seconds"].as_f64().is_some());
        let csv = std::fs::read_to_string(&out).expect("field written");
        let mut lines = csv.lines();
        assert_eq!(lines.next(), Some("s_m,t_m,u_s_m,u_t_m,u_n_m"));
        let centre = lines
            .map(|l| l.split(',').map(|x| x.parse::<f64>().expect("number")).collect::<Vec<_>>())
            .find(|r| (r[0] - 0.5).abs() < 1e-9 && (r[1] - 0.5).abs() < 1e-9)
            .expect("a node at the centre");
        assert!((centre[4] - expect).abs() < 0.01 * expect, "CSV centre {} vs {expect}", centre[4]);
    }
    // --depth-m scales the load to a given depth.
    let j = ok(&[
        "physics",
        "solve",
        "--scene",
        s(&ss),
        "--load",
        s(&point),
        "--depth-m",
        "0.06",
        "--out",
        s(&out),
        "--json",
    ]);
    assert_eq!(j["max_abs_u_n_m"].as_f64(), Some(0.06));
    let scale = j["load_scale"].as_f64().unwrap_or(0.0);
    assert!((scale * 0.0116008 * 2.0 / D - 0.06).abs() < 0.01 * 0.06, "scale {scale}");
    let peak = std::fs::read_to_string(&out)
        .expect("csv")
        .lines()
        .skip(1)
        .filter_map(|l| l.rsplit(',').next().and_then(|x| x.parse::<f64>().ok()))
        .fold(0.0f64, |m, x| m.max(x.abs()));
    assert!((peak - 0.06).abs() < 1e-3, "{peak}");
    // --mesh sets the output grid.
    ok(&["physics", "solve", "--scene", s(&ss), "--load", s(&uniform), "--mesh", "10", "--out", s(&out), "--json"]);
    assert_eq!(std::fs::read_to_string(&out).expect("csv").lines().count(), 1 + 11 * 11);
}

#[test]
fn every_boundary_kind_and_in_plane_loads_solve() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let scene = plate_scene(d, "mixed.toml", ["free", "pinned", "simply-supported", "clamped"], [0.8, 1.2]);
    let load = write(
        d,
        "l.toml",
        "[[point]]\nat_m = [0.2, 0.3]\nforce_n = [0.5, -0.25, 1.0]\n\n[[point]]\nat_m = [0.6, 0.9]\n\
         force_n = [0.0, 0.0, -0.5]\n\n[[pressure]]\nnormal_pa = 0.4\n",
    );
    let out = d.join("u.csv");
    let j = ok(&["physics", "solve", "--scene", s(&scene), "--load", s(&load), "--out", s(&out), "--json"]);
    assert!(j["max_abs_u_n_m"].as_f64().is_some_and(|w| w > 0.0 && w.is_finite()));
    let csv = std::fs::read_to_string(&out).expect("csv");
    let rows: Vec<Vec<f64>> =
        csv.lines().skip(1).map(|l| l.split(',').map(|x| x.parse().expect("number")).collect()).collect();
    // In-plane loads move the sheet in its plane; the clamped edge t = H stays put.
    assert!(rows.iter().any(|r| r[2].abs() > 0.0));
    let on = |pred: &dyn Fn(&[f64]) -> bool| -> Vec<&Vec<f64>> {
        let edge: Vec<&Vec<f64>> = rows.iter().filter(|r| pred(r)).collect();
        assert!(edge.len() >= 10, "only {} grid nodes on the edge", edge.len());
        edge
    };
    for r in on(&|r| (r[1] - 1.2).abs() < 1e-12) {
        assert!(r[2].abs() < 1e-15 && r[3].abs() < 1e-15 && r[4].abs() < 1e-15, "{r:?}");
    }
    // The pinned edge s = W holds u_n and in-plane motion; the simply supported t = 0 holds u_n only.
    for r in on(&|r| (r[0] - 0.8).abs() < 1e-12) {
        assert!(r[4].abs() < 1e-15 && r[2].abs() < 1e-15, "{r:?}");
    }
    assert!(on(&|r| r[1] == 0.0).iter().all(|r| r[4].abs() < 1e-15));
    assert!(rows.iter().filter(|r| r[1] == 0.0 && r[0] > 0.0 && r[0] < 0.8).any(|r| r[2].abs() > 0.0));
}

#[test]
fn modes_and_simulate_follow_their_contracts() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let (a, b) = (1.0, 1.4);
    let ss = plate_scene(d, "ss.toml", ["simply-supported"; 4], [a, b]);
    let j = ok(&["physics", "modes", "--scene", s(&ss), "--count", "6", "--json"]);
    let f: Vec<f64> = j["frequencies_hz"].as_array().expect("array").iter().filter_map(|x| x.as_f64()).collect();
    let mut exact: Vec<f64> = (1..5)
        .flat_map(|m| (1..5).map(move |n| (m as f64, n as f64)))
        .map(|(m, n)| {
            std::f64::consts::PI.powi(2) * ((m / a).powi(2) + (n / b).powi(2)) * (D / 0.5f64).sqrt()
                / std::f64::consts::TAU
        })
        .collect();
    exact.sort_by(f64::total_cmp);
    assert_eq!(f.len(), 6);
    for i in 0..6 {
        assert!((f[i] - exact[i]).abs() < 0.01 * exact[i], "mode {i}: {} vs {}", f[i], exact[i]);
    }
    let load = write(d, "p.toml", "[[point]]\nat_m = [0.5, 0.7]\nforce_n = [0.0, 0.0, 0.1]\n");
    // 0.5 s at 20 fps with 16 modes; `extra` adds the wind flags. Returns the index and
    // each frame's largest |u_n|.
    let simulate = |name: &str, extra: &[&str]| {
        let out = d.join(name);
        let mut args = vec!["physics", "simulate", "--scene", s(&ss), "--load", s(&load)];
        args.extend_from_slice(&["--seconds", "0.5", "--fps", "20", "--modes", "16", "--out", s(&out), "--json"]);
        args.extend_from_slice(extra);
        let index = ok(&args);
        let peaks: Vec<f64> = index["frames"]
            .as_array()
            .expect("frames")
            .iter()
            .map(|f| f["max_abs_u_n_m"].as_f64().expect("max_abs_u_n_m"))
            .collect();
        (index, peaks, out)
    };
    let (index, windy, out) = simulate("sim", &["--wind", "medium", "--seed", "0"]);
    let frames = index["frames"].as_array().expect("frames");
    assert_eq!(frames.len(), 11);
    assert!(out.join("index.json").is_file() && out.join("frame_0010.csv").is_file());
    assert_eq!(frames[0]["max_abs_u_n_m"].as_f64(), Some(0.0));
    assert!(windy[10] > 0.0 && windy[10].is_finite());
    // The wind adds motion beyond the constant load.
    let (_, still, _) = simulate("still", &[]);
    let largest = still.iter().fold(0.0f64, |m, v| m.max(*v));
    let change = windy.iter().zip(&still).map(|(w, c)| (w - c).abs()).fold(0.0, f64::max);
    assert!(largest > 0.0 && change > 0.05 * largest, "wind changes |u_n| by {change} m of {largest} m");
    // --seed: the same seed gives the same frames, another seed other ones.
    let (_, again, again_out) = simulate("again", &["--wind", "medium", "--seed", "0"]);
    assert_eq!(again, windy);
    let read = |dir: &Path| std::fs::read_to_string(dir.join("frame_0010.csv")).expect("frame");
    assert_eq!(read(&again_out), read(&out));
    let (_, other, _) = simulate("other", &["--wind", "medium", "--seed", "1"]);
    assert!(other.iter().zip(&windy).any(|(a, b)| (a - b).abs() > 1e-3 * largest), "{other:?} vs {windy:?}");
}

#[test]
fn bad_inputs_are_clear_errors() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let free = plate_scene(d, "free.toml", ["free"; 4], [1.0, 1.0]);
    let load = write(d, "p.toml", "[[point]]\nat_m = [0.5, 0.5]\nforce_n = [0.0, 0.0, 1.0]\n");
    let out = d.join("u.csv");
    let e = fails(&["physics", "solve", "--scene", s(&free), "--load", s(&load), "--out", s(&out)]);
    assert!(e.contains("move freely"), "{e}");
    let e = fails(&["physics", "solve", "--scene", s(&d.join("none.toml")), "--load", s(&load), "--out", s(&out)]);
    assert!(e.contains("none.toml"), "{e}");
    let bad_load = write(d, "bad.toml", "[[point]]\nat_m = [0.5, 0.5]\nforce = [0.0, 0.0, 1.0]\n");
    let ss = plate_scene(d, "ss.toml", ["simply-supported"; 4], [1.0, 1.0]);
    let e = fails(&["physics", "solve", "--scene", s(&ss), "--load", s(&bad_load), "--out", s(&out)]);
    assert!(e.contains("bad.toml") && e.contains("force"), "{e}");
    let inplane = write(d, "ip.toml", "[[point]]\nat_m = [0.5, 0.5]\nforce_n = [1.0, 0.0, 0.0]\n");
    let e = fails(&["physics", "solve", "--scene", s(&ss), "--load", s(&inplane), "--out", s(&out)]);
    assert!(e.contains("in-plane"), "{e}");
    let preset = write(
        d,
        "velvet.toml",
        &std::fs::read_to_string(&ss).expect("scene").replace("[material]\n", "[material]\npreset = \"velvet\"\n"),
    );
    let e = fails(&["physics", "modes", "--scene", s(&preset), "--count", "3"]);
    assert!(e.contains("velvet") && e.contains("material.preset"), "{e}");
    let e = fails(&["physics", "simulate", "--scene", s(&ss), "--wind", "gale", "--out", s(&d.join("x"))]);
    assert!(e.contains("gale"), "{e}");
}
