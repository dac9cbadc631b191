//! Camera spectral sensitivities (PHYSICS.md §4) and the raw-to-XYZ matrix T (§5).
//!
//! PCA of the 28-camera database (Jiang et al. 2013) with the BioFaces recipe: per camera and
//! channel unit sum, stacked 99-vectors, covariance with N-1, 2 components scaled by
//! sqrt(eigenvalue), each flipped so that its largest-magnitude element is positive; computed on
//! the native 10 nm grid with Point Grey Grasshopper 50S5C shifted 20 nm (the `*_biofaces`
//! data). Model: S = max(0, μ + PC·b), b ∈ [-3, 3]².

use nalgebra::{DMatrix, Matrix3, SymmetricEigen};

use crate::error::{Error, Result};
use crate::spectra::{CameraDatabase, Grid, Table, files, interp_linear};

/// Number of camera parameters (PCA weights b).
pub const N_CAMERA_PARAMS: usize = 2;
/// b = 6·sigmoid(z) - 3.
pub const B_RANGE: f64 = 3.0;
/// The D65 white the rows of T are scaled to: Σ(D65·x̄ȳz̄)/Σ D65 on the 10 nm grid, 4 decimals.
pub const WHITE_D65: [f64; 3] = [0.3253, 0.3425, 0.3723];

/// Which variant of the database the PCA is computed from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PcaVariant {
    /// Grasshopper 50S5C shifted 20 nm, as the original code's data (the default).
    Biofaces,
    /// The text file as it is.
    AsIs,
}

/// Per-channel (R, G, B) curves on some grid.
pub type Rgb<T> = [T; 3];

/// PCA of the camera database on its native 10 nm grid.
#[derive(Debug, Clone)]
pub struct CameraPca {
    pub mean: Rgb<Vec<f64>>,
    pub components: [Rgb<Vec<f64>>; 2],
    pub eigenvalues: [f64; 2],
}

fn unit_sum(v: &[f64]) -> Vec<f64> {
    let s: f64 = v.iter().sum();
    v.iter().map(|x| x / s).collect()
}

fn split99(v: &[f64]) -> Rgb<Vec<f64>> {
    [v[0..33].to_vec(), v[33..66].to_vec(), v[66..99].to_vec()]
}

impl CameraPca {
    pub fn compute(db: &CameraDatabase, variant: PcaVariant) -> Result<Self> {
        let curves = match variant {
            PcaVariant::Biofaces => db.biofaces_curves(),
            PcaVariant::AsIs => db.curves.clone(),
        };
        let n = curves.len();
        let rows: Vec<Vec<f64>> = curves
            .iter()
            .map(|c| c.iter().flat_map(|ch| unit_sum(ch)).collect())
            .collect();
        let x = DMatrix::from_fn(n, 99, |i, j| rows[i][j]);
        let mean: Vec<f64> = (0..99).map(|j| x.column(j).mean()).collect();
        let xc = DMatrix::from_fn(n, 99, |i, j| x[(i, j)] - mean[j]);
        let cov = (xc.transpose() * &xc) / (n as f64 - 1.0);
        let eig = SymmetricEigen::new(cov);
        let mut order: Vec<usize> = (0..99).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let mut components: [Rgb<Vec<f64>>; 2] = Default::default();
        let mut eigenvalues = [0.0; 2];
        for (k, &idx) in order.iter().take(2).enumerate() {
            let mut v: Vec<f64> = eig.eigenvectors.column(idx).iter().copied().collect();
            let big = v
                .iter()
                .copied()
                .fold(0.0f64, |m, e| if e.abs() > m.abs() { e } else { m });
            if big < 0.0 {
                v.iter_mut().for_each(|e| *e = -*e);
            }
            let lambda = eig.eigenvalues[idx];
            if lambda.is_nan() || lambda <= 0.0 {
                return Err(Error::Internal(
                    "camera PCA: non-positive leading eigenvalue".into(),
                ));
            }
            eigenvalues[k] = lambda;
            components[k] = split99(&v.iter().map(|e| e * lambda.sqrt()).collect::<Vec<_>>());
        }
        Ok(Self {
            mean: split99(&mean),
            components,
            eigenvalues,
        })
    }

    /// μ and the two components on `grid` (pre-ReLU, so the model stays linear in b).
    pub fn on_grid(&self, grid: &Grid) -> (Rgb<Vec<f64>>, [Rgb<Vec<f64>>; 2]) {
        let f = |c: &Rgb<Vec<f64>>| resample_rgb(c, grid);
        (
            f(&self.mean),
            [f(&self.components[0]), f(&self.components[1])],
        )
    }

    /// S(b) = max(0, μ + PC·b) on `grid`.
    pub fn sensitivities(&self, b: [f64; 2], grid: &Grid) -> Rgb<Vec<f64>> {
        let (mu, pc) = self.on_grid(grid);
        std::array::from_fn(|c| {
            (0..grid.len())
                .map(|k| (mu[c][k] + pc[0][c][k] * b[0] + pc[1][c][k] * b[1]).max(0.0))
                .collect()
        })
    }
}

/// Resample 10 nm curves to `grid`; scaled by step/10 so a unit-sum 10 nm curve keeps a sum ≈ 1.
pub fn resample_rgb(c: &Rgb<Vec<f64>>, grid: &Grid) -> Rgb<Vec<f64>> {
    let native = Grid::paper();
    let scale = grid.step_nm() as f64 / 10.0;
    std::array::from_fn(|ch| {
        grid.wavelengths()
            .iter()
            .map(|&l| {
                scale
                    * interp_linear(native.wavelengths(), &c[ch], l).expect("grid inside 400..720")
            })
            .collect()
    })
}

/// Sensitivities of a database camera as the decoder uses them: each channel unit sum on the
/// native grid, then resampled. `biofaces`: use the 20 nm-corrected Grasshopper 50S5C.
pub fn named_sensitivities(
    db: &CameraDatabase,
    index: usize,
    grid: &Grid,
    biofaces: bool,
) -> Rgb<Vec<f64>> {
    let curves = if biofaces {
        db.biofaces_curves()
    } else {
        db.curves.clone()
    };
    let c = &curves[index];
    resample_rgb(&[unit_sum(&c[0]), unit_sum(&c[1]), unit_sum(&c[2])], grid)
}

/// CIE 1931 2° colour matching functions on `grid`.
pub fn cmf_on_grid(grid: &Grid) -> Result<Rgb<Vec<f64>>> {
    let t = Table::parse("cie1931_2deg_cmf_1nm.csv", files::CMF_1NM)?;
    Ok([
        t.on_grid("x_bar", grid)?,
        t.on_grid("y_bar", grid)?,
        t.on_grid("z_bar", grid)?,
    ])
}

/// T: least-squares fit XYZ ≈ M·RGB of the CMFs from the sensitivities over the grid,
/// M = (C·Sᵀ)(S·Sᵀ)⁻¹, then rows scaled so that T·(1,1,1) = the D65 white. Row-major.
pub fn t_matrix(s: &Rgb<Vec<f64>>, cmf: &Rgb<Vec<f64>>) -> Result<[[f64; 3]; 3]> {
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let sst = Matrix3::from_fn(|i, j| dot(&s[i], &s[j]));
    let cst = Matrix3::from_fn(|i, j| dot(&cmf[i], &s[j]));
    let inv = sst.try_inverse().ok_or_else(|| {
        Error::invalid("camera", "three linearly independent channel sensitivities")
    })?;
    let m = cst * inv;
    Ok(std::array::from_fn(|r| {
        let row_sum = m[(r, 0)] + m[(r, 1)] + m[(r, 2)];
        std::array::from_fn(|c| WHITE_D65[r] / row_sum * m[(r, c)])
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference() -> Table {
        // The reference file has a `channel` text column: drop it before parsing numbers.
        let text: String = files::CAMSPEC_PCA_REF
            .lines()
            .map(|l| {
                let mut f: Vec<&str> = l.split(',').collect();
                f.remove(1);
                f.join(",") + "\n"
            })
            .collect();
        Table::parse(
            "camspec_pca_reference.csv",
            Box::leak(text.into_boxed_str()),
        )
        .unwrap()
    }

    #[test]
    fn pca_matches_the_reference_mean_and_components() {
        let db = CameraDatabase::load().unwrap();
        let r = reference();
        for (variant, suffix, eig) in [
            (PcaVariant::Biofaces, "biofaces", [0.0021997, 0.0021090]),
            (PcaVariant::AsIs, "asis", [0.0037931, 0.0021176]),
        ] {
            let pca = CameraPca::compute(&db, variant).unwrap();
            let flat = |c: &Rgb<Vec<f64>>| c.concat();
            for (name, ours) in [
                (format!("mu_{suffix}"), flat(&pca.mean)),
                (format!("pc1_{suffix}"), flat(&pca.components[0])),
                (format!("pc2_{suffix}"), flat(&pca.components[1])),
            ] {
                let want = r.column(&name).unwrap();
                let err = ours
                    .iter()
                    .zip(want)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                assert!(err <= 1e-5, "{name}: max error {err}");
            }
            for (k, want) in eig.iter().enumerate().take(2) {
                assert!(
                    (pca.eigenvalues[k] - want).abs() < 5e-7,
                    "{suffix} eigenvalue {k}: {}",
                    pca.eigenvalues[k]
                );
            }
        }
    }

    #[test]
    fn t_matrix_matches_the_readme_check_values() {
        let db = CameraDatabase::load().unwrap();
        let pca = CameraPca::compute(&db, PcaVariant::Biofaces).unwrap();
        let g = Grid::paper();
        let cmf = cmf_on_grid(&g).unwrap();
        let b64 = -3.0 + 6.0 * 63.0 / 127.0;
        let checks: [([f64; 2], [f64; 9]); 4] = [
            (
                [-3.0, -3.0],
                [
                    0.181755, 0.076412, 0.000787, 0.115308, 0.302119, -0.021822, 0.028237,
                    -0.036031, 0.393335,
                ],
            ),
            (
                [b64, b64],
                [
                    0.250646, 0.111795, 0.017137, 0.037077, 0.284762, -0.116583, 0.037576,
                    -0.054057, 0.471745,
                ],
            ),
            (
                [3.0, 3.0],
                [
                    0.339133, 0.181823, 0.070534, -0.121652, 0.201437, -0.296992, 0.107819,
                    -0.040761, 0.598758,
                ],
            ),
            (
                [-3.0, 3.0],
                [
                    0.239742, 0.130491, 0.008792, 0.063668, 0.260775, -0.035560, 0.021891,
                    -0.048766, 0.399068,
                ],
            ),
        ];
        for (b, t) in checks {
            let m = t_matrix(&pca.sensitivities(b, &g), &cmf).unwrap();
            for r in 0..3 {
                for c in 0..3 {
                    // README values are column-major: t[c*3 + r] = T[r][c].
                    assert!(
                        (m[r][c] - t[c * 3 + r]).abs() <= 1e-4,
                        "b {b:?} T[{r}][{c}] {} vs {}",
                        m[r][c],
                        t[c * 3 + r]
                    );
                }
                let row: f64 = m[r].iter().sum();
                assert!((row - WHITE_D65[r]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn named_cameras_are_unit_sum_and_peak_in_order() {
        let db = CameraDatabase::load().unwrap();
        let g = Grid::paper();
        for i in 0..db.names.len() {
            let s = named_sensitivities(&db, i, &g, true);
            let peak = |c: &Vec<f64>| {
                g.wavelengths()[c
                    .iter()
                    .enumerate()
                    .max_by(|a, b| a.1.total_cmp(b.1))
                    .unwrap()
                    .0]
            };
            assert!(
                peak(&s[0]) > peak(&s[1]) && peak(&s[1]) > peak(&s[2]),
                "{}",
                db.names[i]
            );
            for c in &s {
                assert!((c.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            }
        }
    }
}
