//! The `bundlebake` command line: `bake`, `render`, `bench`, `sweep` and `make-scenes`, one
//! file each under `cli/`.

mod cli;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use bundlebake::scene::library;

#[derive(Parser)]
#[command(
    name = "bundlebake",
    version,
    about = "Bakes diffuse global illumination into light maps with global ray-bundles on Vulkan"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Bake the light maps of a glTF scene.
    Bake(cli::bake::BakeCommand),
    /// Merge the shards of a bake (`bake --shard i/N`) into the light maps, previews,
    /// manifest and baked glTF one bake of all their directions writes.
    Merge(cli::merge::MergeCommand),
    /// Measure time per direction, throughput and memory at several bundle resolutions.
    Bench(cli::bench::BenchCommand),
    /// Draw the scene with its baked light maps through a perspective camera (the runtime's
    /// view, through the same tessellation stages as the bake) into a tone-mapped PNG.
    Render(cli::render::RenderCommand),
    /// Bake over a grid of direction counts × bundle resolutions and chart relative RMSE
    /// against time (sweep.csv, sweep.md, sweep.png).
    Sweep(cli::sweep::SweepCommand),
    /// Write the bundled scenes (Cornell box and analytic test scenes) into a directory.
    MakeScenes { dir: PathBuf },
}

fn main() -> ExitCode {
    let result = match Cli::parse().command {
        Command::Bake(command) => command.run(),
        Command::Merge(command) => command.run(),
        Command::Bench(command) => command.run(),
        Command::Render(command) => command.run(),
        Command::Sweep(command) => command.run(),
        Command::MakeScenes { dir } => library::write_bundled(&dir).map(|paths| {
            for p in paths {
                println!("wrote {}", p.display());
            }
        }),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
