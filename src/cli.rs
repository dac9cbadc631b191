//! The command line: parses arguments and calls the library. Exit codes: 0 ok, 2 bad input,
//! 1 internal failure.

use clap::{Parser, Subcommand};

use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::inspect::{self, CameraChoice};
use crate::physics::skin::Preset;

#[derive(Parser, Debug)]
#[command(
    name = "biofacenet",
    version,
    about = "Biophysical face appearance: BioFaceNet decomposition and PPG-driven face video synthesis"
)]
pub struct Cli {
    /// Tensor backend.
    #[arg(long, global = true, value_enum, default_value_t = Backend::Flex)]
    pub backend: Backend,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Print one piece of the physics as JSON.
    Inspect {
        #[command(subcommand)]
        what: InspectCmd,
    },
    /// Measure accuracy against time for the decoder's knobs.
    Bench {
        /// Which benchmark: `lut` (table size vs analytic reflectance).
        #[arg(long, default_value = "lut")]
        only: String,
        /// Fewer repetitions.
        #[arg(long)]
        quick: bool,
    },
}

#[derive(Subcommand, Debug)]
pub enum InspectCmd {
    /// Skin reflectance spectrum R(λ) for fmel, fblood (analytic, f64).
    Skin {
        #[arg(long)]
        fmel: f64,
        #[arg(long)]
        fblood: f64,
        #[arg(long, default_value = "paper")]
        preset: Preset,
        /// Wavelength step, nm (divides 320).
        #[arg(long, default_value_t = 10)]
        step: u32,
    },
    /// Relative SPD of an illuminant (A and D: 100 at 560 nm; F as tabulated by CIE).
    Light {
        /// a, d, f1..f12.
        #[arg(long)]
        kind: String,
        /// CCT in K for --kind d (4000..25000).
        #[arg(long)]
        cct: Option<f64>,
        #[arg(long, default_value_t = 10)]
        step: u32,
    },
    /// Camera sensitivities as the decoder uses them and T (wb raw → XYZ, row-major).
    Camera {
        /// PCA weights `b1,b2` in [-3, 3].
        #[arg(
            long,
            conflicts_with = "name",
            required_unless_present = "name",
            allow_hyphen_values = true
        )]
        b: Option<String>,
        /// A database camera, e.g. "Canon 40D".
        #[arg(long)]
        name: Option<String>,
        #[arg(long, default_value_t = 10)]
        step: u32,
    },
    /// One pixel through the whole image formation.
    Pixel {
        #[arg(long)]
        fmel: f64,
        #[arg(long)]
        fblood: f64,
        /// d:6500, d65, a, f1..f12.
        #[arg(long)]
        light: String,
        #[arg(
            long,
            conflicts_with = "name",
            required_unless_present = "name",
            allow_hyphen_values = true
        )]
        b: Option<String>,
        #[arg(long)]
        name: Option<String>,
        #[arg(long, default_value = "paper")]
        preset: Preset,
        #[arg(long, default_value_t = 10)]
        step: u32,
    },
}

fn camera_choice(b: Option<String>, name: Option<String>) -> Result<CameraChoice> {
    match (b, name) {
        (Some(b), None) => CameraChoice::parse_b(&b),
        (None, Some(n)) => Ok(CameraChoice::Name(n)),
        _ => Err(Error::invalid("camera", "exactly one of --b or --name")),
    }
}

fn print_json(v: &serde_json::Value) -> Result<()> {
    println!(
        "{}",
        serde_json::to_string_pretty(v).map_err(|e| Error::Internal(e.to_string()))?
    );
    Ok(())
}

/// Run a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Inspect { what } => {
            let v = match what {
                InspectCmd::Skin {
                    fmel,
                    fblood,
                    preset,
                    step,
                } => inspect::skin(fmel, fblood, preset, step)?,
                InspectCmd::Light { kind, cct, step } => inspect::light(&kind, cct, step)?,
                InspectCmd::Camera { b, name, step } => {
                    inspect::camera(&camera_choice(b, name)?, step)?
                }
                InspectCmd::Pixel {
                    fmel,
                    fblood,
                    light,
                    b,
                    name,
                    preset,
                    step,
                } => inspect::pixel(fmel, fblood, &light, &camera_choice(b, name)?, preset, step)?,
            };
            print_json(&v)
        }
        Command::Bench { only, quick } => match only.as_str() {
            "lut" => {
                let rows = crate::bench::lut_vs_analytic(cli.backend, quick)?;
                print!("{}", crate::bench::lut_table_markdown(&rows));
                Ok(())
            }
            other => Err(Error::invalid("only", format!("`lut`, got `{other}`"))),
        },
    }
}
