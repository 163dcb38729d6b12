//! `selvedge`: the exhibition station's command line. It wires the layers together
//! (scene generation, training, rendering, evaluation, the demo); only this crate knows
//! all of them, reads configs and creates channels (DESIGN §1).

mod cmd;
mod output;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Selvedge: textile artworks as neural radiance fields that answer touch.
#[derive(Parser, Debug)]
#[command(name = "selvedge", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Generate a synthetic textile scene (exact ground truth) as a transforms.json dataset.
    Scene(cmd::scene::SceneArgs),
    /// Train a hash-grid radiance field on a dataset's training split.
    Train(cmd::train::TrainArgs),
    /// Render every view of a dataset split with a trained model.
    Render(cmd::render::RenderArgs),
    /// Bake a trained model onto its sheet's surface for the surface renderer.
    Bake(cmd::bake::BakeArgs),
    /// Recover how the fabric moved from views of it deformed (grid, modes or a contact load).
    FitDeformation(cmd::fit::FitDeformationArgs),
    /// Identify the fabric's bending rigidity and damping from a filmed sequence of it ringing down.
    FitMaterial(cmd::fit_material::FitMaterialArgs),
    /// Score rendered views against a split's images (PSNR, SSIM).
    Eval(cmd::eval::EvalArgs),
    /// Signal filters over CSV streams (One Euro).
    Filter(cmd::filter::FilterArgs),
    /// HID digitizers: report layout of a recorded device, its reports decoded.
    Hid(cmd::hid::HidArgs),
    /// Serial IMUs: a recorded stream decoded packet by packet.
    Imu(cmd::imu::ImuArgs),
    /// Synthetic device recordings from gesture scripts (HID touch, serial IMU), with ground truth.
    Mock(cmd::mock::MockArgs),
    /// Recorded devices through the perception pipeline: InputFrames as JSON lines.
    Replay(cmd::replay::ReplayArgs),
    /// The sheet solver: static solves, natural modes, simulation in wind.
    Physics(cmd::physics::PhysicsArgs),
    /// Attached HID devices and serial ports, as the drivers see them.
    Devices(cmd::devices::DevicesArgs),
    /// Record a real HID or serial device for a while into a recording file.
    Record(cmd::record::RecordArgs),
    /// The station window: a view of a trained model rendered on the GPU.
    View(cmd::view::ViewArgs),
    /// The exhibition station: devices or recordings → fabric motion → frames.
    Station(cmd::station::StationArgs),
    /// The whole pipeline on the built-in tapestry: scene, train, render, eval.
    Demo(cmd::demo::DemoArgs),
}

/// Log lines to stderr (filtered by `SELVEDGE_LOG`), and with `trace` every span into a
/// Chrome trace file (opens in Perfetto); the guard flushes the trace when dropped.
fn init_tracing(trace: Option<&std::path::Path>) -> Option<tracing_chrome::FlushGuard> {
    use tracing_subscriber::layer::SubscriberExt;
    use tracing_subscriber::util::SubscriberInitExt;
    use tracing_subscriber::Layer;
    let log = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        // Warnings (a declared band that cuts density off, a lost device, a refused load)
        // are shown unless SELVEDGE_LOG says otherwise.
        .with_filter(
            tracing_subscriber::EnvFilter::try_from_env("SELVEDGE_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        );
    let (chrome, guard) = match trace {
        Some(path) => {
            let (layer, guard) = tracing_chrome::ChromeLayerBuilder::new().file(path).include_args(true).build();
            (Some(layer), Some(guard))
        }
        None => (None, None),
    };
    tracing_subscriber::registry().with(log).with(chrome).init();
    guard
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let trace = match &cli.command {
        Command::Station(a) => a.trace_path(),
        _ => None,
    };
    let _trace = init_tracing(trace.as_deref());
    let result = match cli.command {
        Command::Scene(a) => cmd::scene::run(a),
        Command::Train(a) => cmd::train::run(a).map(|_| ()),
        Command::Render(a) => cmd::render::run(a).map(|_| ()),
        Command::Bake(a) => cmd::bake::run(a).map(|_| ()),
        Command::FitDeformation(a) => cmd::fit::run(a).map(|_| ()),
        Command::FitMaterial(a) => cmd::fit_material::run(a).map(|_| ()),
        Command::Eval(a) => cmd::eval::run(a).map(|_| ()),
        Command::Filter(a) => cmd::filter::run(a),
        Command::Hid(a) => cmd::hid::run(a),
        Command::Imu(a) => cmd::imu::run(a),
        Command::Mock(a) => cmd::mock::run(a),
        Command::Physics(a) => cmd::physics::run(a),
        Command::Devices(a) => cmd::devices::run(a),
        Command::Record(a) => cmd::record::run(a),
        Command::Replay(a) => cmd::replay::run(a),
        Command::Demo(a) => cmd::demo::run(a),
        Command::View(a) => cmd::view::run(a),
        Command::Station(a) => cmd::station::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
