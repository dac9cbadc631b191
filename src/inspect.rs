//! `biofacenet inspect`: the physics, one piece at a time, as JSON (f64 scalar references).

use serde_json::{Value, json};

use crate::error::{Error, Result};
use crate::physics::camera::{self, CameraPca, PcaVariant, Rgb};
use crate::physics::image::render_pixel;
use crate::physics::light::{Illuminant, LightBasis};
use crate::physics::skin::{Preset, SkinModel};
use crate::spectra::{CameraDatabase, Grid};

fn fraction(field: &str, v: f64) -> Result<f64> {
    if v.is_finite() && (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(Error::invalid(
            field,
            format!("a volume fraction in [0, 1], got {v}"),
        ))
    }
}

/// Skin reflectance spectrum (analytic, f64).
pub fn skin(fmel: f64, fblood: f64, preset: Preset, step_nm: u32) -> Result<Value> {
    let grid = Grid::new(step_nm)?;
    let r = SkinModel::new(preset, &grid)?
        .reflectance(fraction("fmel", fmel)?, fraction("fblood", fblood)?);
    Ok(
        json!({ "wavelength_nm": grid.wavelengths(), "reflectance": r, "preset": preset, "fmel": fmel, "fblood": fblood }),
    )
}

/// Relative SPD of a named illuminant (CIE convention: A and D are 100 at 560 nm; F as tabulated).
pub fn light(kind: &str, cct: Option<f64>, step_nm: u32) -> Result<Value> {
    let ill = match (kind.to_ascii_lowercase().as_str(), cct) {
        ("d", Some(t)) => Illuminant::daylight(t)?,
        ("d", None) => return Err(Error::invalid("cct", "--cct <K> with --kind d")),
        (_, Some(_)) => return Err(Error::invalid("cct", "--cct only with --kind d")),
        (k, None) => Illuminant::parse(k)?,
    };
    let grid = Grid::new(step_nm)?;
    let spd = LightBasis::new(&grid)?.relative(ill);
    Ok(json!({ "wavelength_nm": grid.wavelengths(), "spd": spd, "illuminant": ill }))
}

/// A camera given by PCA weights or by database name.
pub enum CameraChoice {
    B([f64; 2]),
    Name(String),
}

/// A resolved camera: sensitivities, T (row-major, wb → XYZ) and a JSON description.
pub type ResolvedCamera = (Rgb<Vec<f64>>, [[f64; 3]; 3], Value);

impl CameraChoice {
    pub fn parse_b(s: &str) -> Result<Self> {
        let bad = || {
            Error::invalid(
                "b",
                format!("two comma-separated numbers in [-3, 3], e.g. `0.5,-1`, got `{s}`"),
            )
        };
        let v: Vec<f64> = s
            .split(',')
            .map(|p| p.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| bad())?;
        match v.as_slice() {
            [a, b] if a.is_finite() && b.is_finite() && a.abs() <= 3.0 && b.abs() <= 3.0 => {
                Ok(CameraChoice::B([*a, *b]))
            }
            _ => Err(bad()),
        }
    }

    /// Sensitivities as the decoder uses them and T (row-major, wb → XYZ).
    pub fn resolve(&self, grid: &Grid) -> Result<ResolvedCamera> {
        let db = CameraDatabase::load()?;
        let (s, label) = match self {
            CameraChoice::B(b) => (
                CameraPca::compute(&db, PcaVariant::Biofaces)?.sensitivities(*b, grid),
                json!({ "b": b }),
            ),
            CameraChoice::Name(n) => {
                let i = db.find(n)?;
                (
                    camera::named_sensitivities(&db, i, grid, true),
                    json!({ "name": db.names[i] }),
                )
            }
        };
        let t = camera::t_matrix(&s, &camera::cmf_on_grid(grid)?)?;
        Ok((s, t, label))
    }
}

pub fn camera(choice: &CameraChoice, step_nm: u32) -> Result<Value> {
    let grid = Grid::new(step_nm)?;
    let (s, t, label) = choice.resolve(&grid)?;
    Ok(
        json!({ "wavelength_nm": grid.wavelengths(), "r": s[0], "g": s[1], "b": s[2], "t_matrix": t, "camera": label }),
    )
}

/// One pixel: skin under a light seen by a camera (unit-sum E, as the decoder).
pub fn pixel(
    fmel: f64,
    fblood: f64,
    light: &str,
    choice: &CameraChoice,
    preset: Preset,
    step_nm: u32,
) -> Result<Value> {
    let grid = Grid::new(step_nm)?;
    let r = SkinModel::new(preset, &grid)?
        .reflectance(fraction("fmel", fmel)?, fraction("fblood", fblood)?);
    let ill = Illuminant::parse(light)?;
    let (w, cct) = ill.one_hot();
    let e = LightBasis::new(&grid)?.mixture(&w, cct);
    let (s, t, label) = choice.resolve(&grid)?;
    let p = render_pixel(&r, &e, &s, &t);
    Ok(
        json!({ "raw": p.raw, "white_balanced": p.white_balanced, "linear_srgb": p.linear_srgb,
               "illuminant": ill, "camera": label, "preset": preset }),
    )
}
