//! Perception benchmark (run by `cargo xtask bench perception`): the 1 kHz pipeline —
//! decode → align → resample → filter → gestures — with ten fingers moving on a real
//! digitizer's reports and an IMU streaming, all generated with ground truth.
//!
//! 1. Cost: the session is fed tick by tick (the events due by each tick, then the tick)
//!    and every tick is timed; CPU share = total time / session length, with the per-tick
//!    distribution.
//! 2. Latency: the same session replayed in real time on the host clock by a device
//!    thread, the pipeline on its own thread sleeping to each tick's deadline; lateness =
//!    when the frame came out − (tick time + the resampler's delay).
//! 3. Error: what that speed buys — contact positions against the true finger paths,
//!    and attitude against the true tilt.
//!
//! Prints Markdown for docs/benchmarks.md.

use std::sync::Arc;

use selvedge_mock::generator::{GestureScript, HidGenerator, HidSession, ImuGenerator, ImuSession};
use selvedge_mock::recording::Recording;
use selvedge_mock::replay::{Replay, ReplaySource};
use selvedge_perception::device::SerialProtocol;
use selvedge_perception::device::{DeviceEvent, DeviceId};
use selvedge_perception::filters::ahrs::tilt_deg;
use selvedge_perception::pipeline::{PerceptionPipeline, PipelineParams};
use selvedge_types::{Clock, InputFrame, MonotonicClock, Timestamp};

const SECONDS: f64 = 20.0;

fn fixture(path: &str) -> Vec<u8> {
    let p = format!("{}/../../../shared/fixtures/hid/{path}", env!("CARGO_MANIFEST_DIR"));
    Recording::read(std::path::Path::new(&p))
        .unwrap_or_else(|e| panic!("{e}: the shared fixtures must sit beside the checkout"))
        .descriptor
        .unwrap_or_else(|| panic!("{p}: no descriptor"))
}

/// Ten fingers, each sweeping a zig-zag across the screen for the whole session.
fn script() -> GestureScript {
    let mut paths = Vec::new();
    for i in 0..10 {
        let x = 0.05 + 0.09 * i as f64;
        let mut pts = Vec::new();
        for k in 0..=20 {
            let y = if k % 2 == 0 { 0.1 } else { 0.9 };
            pts.push(format!("[{:.3}, {y}]", x + 0.02 * (k % 3) as f64));
        }
        paths.push(format!("[{}]", pts.join(", ")));
    }
    let text = format!(
        "[options]\nseed = 9\nrate_hz = 120\nimu_rate_hz = 200\ndrift_ppm = 50\nlatency_ms = 0.5\njitter_ms = 1.0\n\
         gyro_bias_deg_s = [0.8, -0.5, 0.3]\ngyro_noise_deg_s = 0.05\naccel_noise_g = 0.002\n\
         [[touches]]\nstart_s = 0.05\nduration_s = {d}\npaths = [{p}]\n\
         [[rest]]\nstart_s = 0.0\nduration_s = 4.0\n\
         [[tilt]]\naxis = [1, 0, 0]\nangle_deg = 20\nstart_s = 4.0\nduration_s = 2.0\n\
         [[rest]]\nstart_s = 6.0\nduration_s = {r}\n",
        d = SECONDS - 0.1,
        p = paths.join(", "),
        r = SECONDS - 6.0
    );
    GestureScript::from_toml(&text, "perception_bench").unwrap_or_else(|e| panic!("{e}"))
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() as f64 - 1.0) * q).round() as usize]
}

struct Cost {
    cpu_share: f64,
    per_tick_us: Vec<f64>,
    frames: Vec<InputFrame>,
}

/// Feeds the replay tick by tick and times each tick.
fn cost(replay: &Replay) -> Cost {
    let clock = MonotonicClock::new();
    let params = PipelineParams::default();
    let mut pipeline = PerceptionPipeline::new(params).unwrap_or_else(|e| panic!("{e}"));
    let events = replay.events();
    let mut next = 0;
    let ticks = (SECONDS * 1000.0) as u64;
    let mut per_tick = Vec::with_capacity(ticks as usize);
    let mut frames = Vec::with_capacity(ticks as usize);
    let mut out = Vec::new();
    let delay_ns = (params.delay_s * 1e9) as u64;
    let mut total = 0.0;
    for k in 0..ticks {
        let due = Timestamp(k * 1_000_000 + delay_ns);
        let t0 = clock.now();
        while next < events.len() && events[next].time() <= due {
            if !matches!(events[next], DeviceEvent::Disconnected { .. }) {
                pipeline.push(&events[next]);
            }
            next += 1;
        }
        out.clear();
        pipeline.advance(due, &mut out);
        let dt = clock.now().seconds_since(t0);
        total += dt;
        per_tick.push(dt * 1e6);
        frames.append(&mut out);
    }
    Cost { cpu_share: total / SECONDS, per_tick_us: per_tick, frames }
}

/// Real-time replay: device thread → channel → pipeline thread; lateness per frame.
fn latency(replay: &Replay, seconds: f64) -> Vec<f64> {
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::new());
    let (tx, rx) = crossbeam_channel::bounded(4096);
    let _player = replay.spawn_realtime(clock.clone(), tx);
    let params = PipelineParams::default();
    let mut pipeline = PerceptionPipeline::new(params).unwrap_or_else(|e| panic!("{e}"));
    let delay = params.delay_s;
    let mut late = Vec::new();
    let mut out = Vec::new();
    let mut next_tick = 0u64;
    while (next_tick as f64) * 1e-3 < seconds {
        let deadline = next_tick as f64 * 1e-3 + delay;
        // Sleep to the deadline, taking device events as they come.
        loop {
            let now = clock.now().as_secs_f64();
            if now >= deadline {
                break;
            }
            let wait = std::time::Duration::from_secs_f64((deadline - now).min(0.001));
            if let Ok(ev) = rx.recv_timeout(wait) {
                pipeline.push(&ev);
            }
        }
        while let Ok(ev) = rx.try_recv() {
            pipeline.push(&ev);
        }
        out.clear();
        pipeline.advance(clock.now(), &mut out);
        let now = clock.now().as_secs_f64();
        for f in &out {
            late.push((now - (f.time.as_secs_f64() + delay)) * 1e6);
            next_tick = f.tick + 1;
        }
    }
    late
}

fn position_errors(frames: &[InputFrame], hid: &HidSession) -> (f64, f64, f64) {
    // Truth at the tick: the finger's true position then (the device reports it up to a
    // scan period late, and the filter lags, so this is the end-to-end error).
    let (mut raw2, mut filt2, mut n) = (0.0, 0.0, 0usize);
    let mut worst: f64 = 0.0;
    for f in frames.iter().filter(|f| f.tick >= 500) {
        let t = f.time.as_secs_f64();
        for c in &f.contacts {
            let Some(truth) =
                hid.truth.contacts.iter().find(|k| k.contact_id == Some(c.device_id) && k.down_s <= t && t <= k.up_s)
            else {
                continue;
            };
            let p = truth.position_at(t);
            let e_raw = ((c.raw_position[0] - p[0]).powi(2) + (c.raw_position[1] - p[1]).powi(2)).sqrt();
            let e_f = ((c.position[0] - p[0]).powi(2) + (c.position[1] - p[1]).powi(2)).sqrt();
            raw2 += e_raw * e_raw;
            filt2 += e_f * e_f;
            worst = worst.max(e_f);
            n += 1;
        }
    }
    ((raw2 / n.max(1) as f64).sqrt(), (filt2 / n.max(1) as f64).sqrt(), worst)
}

fn tilt_error(frames: &[InputFrame], imu: &ImuSession) -> f64 {
    let mut worst: f64 = 0.0;
    for f in frames.iter().filter(|f| f.tick % 10 == 0 && f.time.as_secs_f64() > 8.0) {
        let Some(a) = f.attitude else { continue };
        let t = f.time.as_secs_f64();
        let Some(s) = imu.truth.samples.iter().min_by(|a, b| (a.time_s - t).abs().total_cmp(&(b.time_s - t).abs()))
        else {
            continue;
        };
        worst = worst.max((tilt_deg(a.quaternion) - tilt_deg(s.q)).abs());
    }
    worst
}

fn main() {
    println!("### Perception pipeline: 10 contacts at 1 kHz\n");
    println!(
        "{SECONDS} s session: ten fingers zig-zagging over the screen (120 Hz reports, 50 ppm drift, \
         0.5 ms + exponential 1 ms transport jitter) and a Selvedge-framed IMU at 200 Hz \
         (gyro bias, noise, a 20° tilt). Release build; one core.\n"
    );
    println!("| digitizer | reports per frame | CPU share of one core | per tick p50 / p99 / max (µs) | position RMS raw / filtered | worst filtered | tilt error after 8 s |");
    println!("|---|---:|---:|---|---|---:|---:|");
    let s = script();
    let imu = ImuGenerator::new(SerialProtocol::Selvedge).generate(&s).unwrap_or_else(|e| panic!("{e}"));
    let mut keep = None;
    for (name, path) in [
        ("FlatFrog 25b5:0002 (20 slots, scan time)", "hid-tools/flatfrog_25b5_0002.hid"),
        ("N-Trig 1b96:0c03 (2 slots: hybrid)", "hid-tools/n_trig_1b96_0c03.hid"),
    ] {
        let hid = HidGenerator::new(&fixture(path)).and_then(|g| g.generate(&s)).unwrap_or_else(|e| panic!("{e}"));
        let reports = hid.truth.frames.iter().map(|f| f.reports).max().unwrap_or(0);
        let sources = [
            ReplaySource::new(&hid.recording, DeviceId(0), path, None).unwrap_or_else(|e| panic!("{e}")),
            ReplaySource::new(&imu.recording, DeviceId(1), "imu", None).unwrap_or_else(|e| panic!("{e}")),
        ];
        let replay = Replay::new(&sources, None);
        // Warm up caches and the allocator once, then measure.
        let _ = cost(&replay);
        let c = cost(&replay);
        let mut per = c.per_tick_us.clone();
        per.sort_by(f64::total_cmp);
        let (raw, filt, worst) = position_errors(&c.frames, &hid);
        let tilt = tilt_error(&c.frames, &imu);
        println!(
            "| {name} | {reports} | {:.2} % | {:.1} / {:.1} / {:.0} | {:.4} / {:.4} | {:.4} | {:.2}° |",
            100.0 * c.cpu_share,
            percentile(&per, 0.5),
            percentile(&per, 0.99),
            per.last().copied().unwrap_or(0.0),
            raw,
            filt,
            worst,
            tilt
        );
        if keep.is_none() {
            keep = Some(replay);
        }
    }
    println!("\nPositions are in screen units (1 = the digitizer's full width); errors are against the true finger path at each tick, so they include the scan period and the filter's lag.\n");
    if let Some(replay) = keep {
        let mut late = latency(&replay, 5.0);
        late.sort_by(f64::total_cmp);
        println!(
            "Real-time replay on the host clock (device thread → bounded channel → pipeline thread sleeping to each deadline), 5 s, {} frames: lateness after the deadline (tick time + 12 ms resampler delay) p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs.",
            late.len(),
            percentile(&late, 0.5),
            percentile(&late, 0.99),
            late.last().copied().unwrap_or(0.0)
        );
    }
}
