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
    /// The whole pipeline on the built-in tapestry: scene, train, render, eval.
    Demo(cmd::demo::DemoArgs),
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_env("SELVEDGE_LOG"))
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Scene(a) => cmd::scene::run(a),
        Command::Train(a) => cmd::train::run(a).map(|_| ()),
        Command::Render(a) => cmd::render::run(a).map(|_| ()),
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
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
