//! Illuminants (PHYSICS.md §3): CIE A from its defining formula, CIE daylight D(T) for any real
//! T (unrounded M1, M2), F1..F12; the softmax mixture the encoder predicts.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::spectra::{Grid, Table, files};

/// Number of mixture components: A, D(T), F1..F12.
pub const N_ILLUMINANTS: usize = 14;
/// Light parameters the encoder predicts: 14 mixture logits + 1 CCT logit.
pub const N_LIGHT_PARAMS: usize = 15;
/// CCT range of the daylight component: T = 4000 + 21000·sigmoid(z) K.
pub const CCT_MIN_K: f64 = 4000.0;
pub const CCT_SPAN_K: f64 = 21000.0;

/// CIE illuminant A, relative SPD (100 at 560 nm), CIE 015:2018 defining formula.
pub fn illuminant_a(lambda_nm: f64) -> f64 {
    let c2: f64 = 1.435e7;
    100.0
        * (560.0 / lambda_nm).powi(5)
        * ((c2 / (2848.0 * 560.0)).exp_m1() / (c2 / (2848.0 * lambda_nm)).exp_m1())
}

/// Chromaticity x_D of CIE daylight at nominal CCT T (4000..25000 K; continuous in T).
pub fn daylight_xd(t: f64) -> f64 {
    if t <= 7000.0 {
        -4.6070e9 / t.powi(3) + 2.9678e6 / t.powi(2) + 0.09911e3 / t + 0.244063
    } else {
        -2.0064e9 / t.powi(3) + 1.9018e6 / t.powi(2) + 0.24748e3 / t + 0.237040
    }
}

/// (M1, M2), unrounded, for nominal CCT T.
pub fn daylight_m1_m2(t: f64) -> (f64, f64) {
    let x = daylight_xd(t);
    let y = -3.000 * x * x + 2.870 * x - 0.275;
    let m = 0.0241 + 0.2562 * x - 0.7341 * y;
    (
        (-1.3515 - 1.7703 * x + 5.9114 * y) / m,
        (0.0300 - 31.4424 * x + 30.0717 * y) / m,
    )
}

/// A named illuminant (for fixed-light scenes and `inspect light`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Illuminant {
    A,
    D { cct: f64 },
    F { index: u8 },
}

impl Illuminant {
    /// Parse `a`, `d:6500`, `d65`, `f2` (case-insensitive).
    pub fn parse(s: &str) -> Result<Self> {
        let low = s.trim().to_ascii_lowercase();
        let bad = || {
            Error::invalid(
                "light",
                format!("`a`, `d:<CCT K>` (4000..25000), `d65` or `f1`..`f12`, got `{s}`"),
            )
        };
        if low == "a" {
            return Ok(Illuminant::A);
        }
        if low == "d65" {
            return Self::daylight(6504.0);
        }
        if let Some(t) = low.strip_prefix("d:").or_else(|| low.strip_prefix('d')) {
            return Self::daylight(t.parse().map_err(|_| bad())?);
        }
        if let Some(i) = low.strip_prefix('f') {
            let index: u8 = i.parse().map_err(|_| bad())?;
            if (1..=12).contains(&index) {
                return Ok(Illuminant::F { index });
            }
        }
        Err(bad())
    }

    pub fn daylight(cct: f64) -> Result<Self> {
        if !(CCT_MIN_K..=CCT_MIN_K + CCT_SPAN_K).contains(&cct) {
            return Err(Error::invalid(
                "cct",
                format!("a daylight CCT in 4000..25000 K, got {cct}"),
            ));
        }
        Ok(Illuminant::D { cct })
    }

    /// Mixture weights that select this illuminant alone, and its CCT (6500 K when not daylight).
    pub fn one_hot(&self) -> ([f64; N_ILLUMINANTS], f64) {
        let mut w = [0.0; N_ILLUMINANTS];
        let cct = match *self {
            Illuminant::A => {
                w[0] = 1.0;
                6500.0
            }
            Illuminant::D { cct } => {
                w[1] = 1.0;
                cct
            }
            Illuminant::F { index } => {
                w[1 + index as usize] = 1.0;
                6500.0
            }
        };
        (w, cct)
    }
}

/// The illuminant tables on a grid.
#[derive(Debug, Clone)]
pub struct LightBasis {
    /// CIE A, relative (100 at 560 nm).
    pub a: Vec<f64>,
    /// Daylight basis S0, S1, S2.
    pub s: [Vec<f64>; 3],
    /// F1..F12 as tabulated by CIE.
    pub f: Vec<Vec<f64>>,
}

impl LightBasis {
    pub fn new(grid: &Grid) -> Result<Self> {
        let a = grid
            .wavelengths()
            .iter()
            .map(|&l| illuminant_a(l))
            .collect();
        let d = Table::parse("cie_d_series_basis_10nm.csv", files::D_BASIS_10NM)?;
        let s = [
            d.on_grid("S0", grid)?,
            d.on_grid("S1", grid)?,
            d.on_grid("S2", grid)?,
        ];
        let ft = Table::parse("cie_illuminants_f1_f12_5nm.csv", files::F1_F12_5NM)?;
        let f = (1..=12)
            .map(|i| ft.on_grid(&format!("F{i}"), grid))
            .collect::<Result<_>>()?;
        Ok(Self { a, s, f })
    }

    /// D(T), relative (100 at 560 nm): S0 + M1·S1 + M2·S2 with unrounded M1, M2.
    pub fn daylight(&self, cct: f64) -> Vec<f64> {
        let (m1, m2) = daylight_m1_m2(cct);
        (0..self.a.len())
            .map(|k| self.s[0][k] + m1 * self.s[1][k] + m2 * self.s[2][k])
            .collect()
    }

    /// Relative SPD of a named illuminant (CIE convention, before any normalisation).
    pub fn relative(&self, ill: Illuminant) -> Vec<f64> {
        match ill {
            Illuminant::A => self.a.clone(),
            Illuminant::D { cct } => self.daylight(cct),
            Illuminant::F { index } => self.f[index as usize - 1].clone(),
        }
    }

    /// E = Σ_k w_k·Ê_k, each component Ê_k normalised to unit sum over the grid; E then has unit
    /// sum when the weights do. `weights`: A, D(cct), F1..F12.
    pub fn mixture(&self, weights: &[f64; N_ILLUMINANTS], cct: f64) -> Vec<f64> {
        let mut e = vec![0.0; self.a.len()];
        let d = self.daylight(cct);
        let comps = std::iter::once(&self.a)
            .chain(std::iter::once(&d))
            .chain(self.f.iter());
        for (w, c) in weights.iter().zip(comps) {
            let sum: f64 = c.iter().sum();
            for (ek, ck) in e.iter_mut().zip(c) {
                *ek += w * ck / sum;
            }
        }
        let total: f64 = e.iter().sum();
        e.iter().map(|v| v / total).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_matches_its_defining_formula_and_the_cie_table() {
        let t1 = Table::parse("a1", files::ILLUM_A_1NM).unwrap();
        for (l, v) in t1.wavelengths.iter().zip(t1.column("value").unwrap()) {
            assert!(
                (illuminant_a(*l) - v).abs() / v < 1e-8,
                "{l}: {} vs {v}",
                illuminant_a(*l)
            );
        }
        let t5 = Table::parse("a5", files::ILLUM_A_5NM).unwrap();
        for (l, v) in t5.wavelengths.iter().zip(t5.column("value").unwrap()) {
            assert!((illuminant_a(*l) - v).abs() / v < 4e-6, "{l}");
        }
        assert!((illuminant_a(560.0) - 100.0).abs() < 1e-12);
    }

    #[test]
    fn m1_m2_match_the_unrounded_parameters() {
        // The params table's first column is the CCT: parse it as the wavelength column.
        let text = files::D_SERIES_PARAMS.replacen("cct_K", "wavelength_nm", 1);
        let p = Table::parse("params", Box::leak(text.into_boxed_str())).unwrap();
        let (m1s, m2s) = (p.column("M1").unwrap(), p.column("M2").unwrap());
        for (i, &t) in p.wavelengths.iter().enumerate() {
            let (m1, m2) = daylight_m1_m2(t);
            assert!(
                (m1 - m1s[i]).abs() < 1e-8 && (m2 - m2s[i]).abs() < 1e-8,
                "{t} K"
            );
        }
    }

    #[test]
    fn daylight_matches_the_computed_d_series_4000_to_25000() {
        // The table uses rounded M1/M2 (differences ≤ 0.021 on values 26..239): ≤ 1e-3 relative.
        let g = Grid::new(5).unwrap();
        let basis = LightBasis::new(&g).unwrap();
        let table = Table::parse("dseries", files::D_SERIES_5NM).unwrap();
        for t in (4000..=25000).step_by(1000) {
            let want = table.on_grid(&format!("D{t}"), &g).unwrap();
            let got = basis.daylight(t as f64);
            for (k, (a, b)) in got.iter().zip(&want).enumerate() {
                assert!(
                    (a - b).abs() / b.abs() < 1e-3,
                    "D{t} at {}: {a} vs {b}",
                    g.wavelengths()[k]
                );
            }
            let k560 = g.wavelengths().iter().position(|&l| l == 560.0).unwrap();
            assert!((got[k560] - 100.0).abs() < 1e-9);
        }
    }

    #[test]
    fn daylight_is_continuous_across_the_7000_k_branch() {
        let (a, b) = (daylight_xd(7000.0), daylight_xd(7000.0 + 1e-6));
        assert!((a - b).abs() < 2e-6);
    }

    #[test]
    fn mixture_has_unit_sum_and_selects_components() {
        let g = Grid::paper();
        let basis = LightBasis::new(&g).unwrap();
        let (w, t) = Illuminant::F { index: 2 }.one_hot();
        let e = basis.mixture(&w, t);
        assert!((e.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let f2: f64 = basis.f[1].iter().sum();
        assert!((e[5] - basis.f[1][5] / f2).abs() < 1e-15);
    }

    #[test]
    fn parse_named_illuminants() {
        assert_eq!(Illuminant::parse("A").unwrap(), Illuminant::A);
        assert_eq!(
            Illuminant::parse("d:6500").unwrap(),
            Illuminant::D { cct: 6500.0 }
        );
        assert_eq!(
            Illuminant::parse("f12").unwrap(),
            Illuminant::F { index: 12 }
        );
        assert!(Illuminant::parse("f13").is_err());
        assert!(Illuminant::parse("d:3000").is_err());
        assert!(Illuminant::parse("x").is_err());
    }
}
