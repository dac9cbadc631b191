//! Spherical-harmonics shading with 9 coefficients per colour channel, in DECA's conventions
//! (Feng et al. 2021, `decalib/utils/renderer.py`, `SRenderY.add_SHlight`; the shading model
//! of Wang et al. 2022, eq. 1): basis order 1, x, y, z, xy, xz, yz, x² − y², 3z² − 1 of the
//! unit normal (x right, y up, z toward the camera), each times DECA's constant factor
//! (the Ramamoorthi–Hanrahan irradiance constants), and `shading_c = Σ_k coeff[k][c] · basis_k`.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// DECA's `constant_factor`, in basis order.
pub fn deca_constants() -> [f64; 9] {
    let c1 = (2.0 * PI / 3.0) * (3.0 / (4.0 * PI)).sqrt();
    let c2 = (PI / 4.0) * 3.0 * (5.0 / (12.0 * PI)).sqrt();
    [
        1.0 / (4.0 * PI).sqrt(),
        c1,
        c1,
        c1,
        c2,
        c2,
        c2,
        (PI / 4.0) * 1.5 * (5.0 / (12.0 * PI)).sqrt(),
        (PI / 4.0) * 0.5 * (5.0 / (4.0 * PI)).sqrt(),
    ]
}

/// The 9 basis polynomials of unit normal `n`, in DECA's order, without their constants.
pub fn polynomials(n: [f64; 3]) -> [f64; 9] {
    let [x, y, z] = n;
    [
        1.0,
        x,
        y,
        z,
        x * y,
        x * z,
        y * z,
        x * x - y * y,
        3.0 * z * z - 1.0,
    ]
}

/// The 9 basis values of unit normal `n`, constants applied.
pub fn basis(n: [f64; 3], k: &[f64; 9]) -> [f64; 9] {
    let p = polynomials(n);
    std::array::from_fn(|j| k[j] * p[j])
}

/// 9 × RGB coefficients, DECA's layout (`[9][3]`).
pub type Coefficients = [[f64; 3]; 9];

/// The shading of unit normal `n` under `sh` (per channel, linear).
pub fn shade(sh: &Coefficients, n: [f64; 3], k: &[f64; 9]) -> [f64; 3] {
    let b = basis(n, k);
    let mut out = [0.0; 3];
    for (j, bj) in b.iter().enumerate() {
        for c in 0..3 {
            out[c] += sh[j][c] * bj;
        }
    }
    out
}

/// `[render] sh`: a named preset or 9 RGB triples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ShSpec {
    Preset(String),
    Coefficients(Vec<[f64; 3]>),
}

impl Default for ShSpec {
    fn default() -> Self {
        ShSpec::Preset("frontal".into())
    }
}

/// A white SH light: ambient `a` (shading a where only the constant term acts) plus a
/// directional part of strength `d` toward unit direction `dir`.
pub fn white(a: f64, d: f64, dir: [f64; 3]) -> Coefficients {
    let k = deca_constants();
    let mut c = [[0.0; 3]; 9];
    let v = [
        a / k[0],
        d * dir[0] / k[1],
        d * dir[1] / k[2],
        d * dir[2] / k[3],
    ];
    for (j, vj) in v.iter().enumerate() {
        c[j] = [*vj; 3];
    }
    c
}

/// A distant white light of strength `d` from unit direction `dir`, as order-2 SH of the
/// clamped cosine d · max(0, n · dir) (Ramamoorthi & Hanrahan 2001: the band weights π, 2π/3,
/// π/4 on the light's own SH): within 0.1 · d of the clamped cosine everywhere, and never below
/// −0.04 · d, where [`white`]'s linear lobe goes to −d on the side facing away.
pub fn directional(d: f64, dir: [f64; 3]) -> Coefficients {
    // Each basis function's normalisation N_j (DECA's constant is the band weight × N_j,
    // except the constant term's, which is N_0 alone) and its polynomial at the light.
    let n1 = (3.0 / (4.0 * PI)).sqrt();
    let n2 = 0.5 * (15.0 / PI).sqrt();
    let p = polynomials(dir);
    let norm = [
        PI / (4.0 * PI).sqrt(),
        n1,
        n1,
        n1,
        n2,
        n2,
        n2,
        0.25 * (15.0 / PI).sqrt(),
        0.25 * (5.0 / PI).sqrt(),
    ];
    std::array::from_fn(|j| [d * norm[j] * p[j]; 3])
}

impl ShSpec {
    /// The coefficients. Presets (white light, shading about 1 on a frontal normal unless
    /// said): `ambient` (1 everywhere: albedo only), `frontal` (0.7 ambient + 0.3 from the
    /// camera, a little above), `side` (0.6 ambient + 0.4 from the viewer's left and above),
    /// `room` (a ceiling light: 0.15 ambient + 0.85 [`directional`] from 63° above the camera's
    /// axis, 0.50 on a frontal normal; the brow, nose and cheekbones lit, the eye sockets and
    /// the jaw's underside in shade).
    pub fn coefficients(&self) -> Result<Coefficients> {
        match self {
            ShSpec::Preset(name) => match name.as_str() {
                "ambient" => Ok(white(1.0, 0.0, [0.0, 0.0, 1.0])),
                "frontal" => Ok(white(
                    0.7,
                    0.3,
                    crate::render::mesh::normalize([0.0, 0.3, 1.0]),
                )),
                "side" => Ok(white(
                    0.6,
                    0.4,
                    crate::render::mesh::normalize([-0.7, 0.3, 0.6]),
                )),
                "room" => {
                    let mut c = white(0.15, 0.0, [0.0, 0.0, 1.0]);
                    let d = directional(0.85, crate::render::mesh::normalize([0.0, 1.0, 0.5]));
                    for (cj, dj) in c.iter_mut().zip(d) {
                        for ch in 0..3 {
                            cj[ch] += dj[ch];
                        }
                    }
                    Ok(c)
                }
                other => Err(Error::invalid(
                    "render.sh",
                    format!(
                        "`ambient`, `frontal`, `side`, `room` or 9 [r, g, b] triples, got `{other}`"
                    ),
                )),
            },
            ShSpec::Coefficients(v) => {
                if v.len() != 9 || v.iter().flatten().any(|x| !x.is_finite()) {
                    return Err(Error::invalid(
                        "render.sh",
                        format!("9 [r, g, b] triples of finite numbers, got {}", v.len()),
                    ));
                }
                let mut c = [[0.0; 3]; 9];
                c.copy_from_slice(v);
                Ok(c)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shading_matches_decas_formula_on_sphere_normals() {
        let k = deca_constants();
        // DECA's constants, written out from their definitions.
        let want = [
            0.282_094_791_773_878_14,
            1.023_326_707_946_488_3,
            1.023_326_707_946_488_3,
            1.023_326_707_946_488_3,
            0.858_085_530_809_783_4,
            0.858_085_530_809_783_4,
            0.858_085_530_809_783_4,
            0.429_042_765_404_891_7,
            0.247_707_956_100_375_7,
        ];
        for j in 0..9 {
            assert!((k[j] - want[j]).abs() < 1e-12, "constant {j}: {}", k[j]);
        }
        let sh: Coefficients =
            std::array::from_fn(|j| [0.1 * j as f64 + 0.3, -0.05 * j as f64, 0.2]);
        for i in 0..50 {
            // A spiral of unit normals over the sphere.
            let zc = 1.0 - 2.0 * (i as f64 + 0.5) / 50.0;
            let r = (1.0 - zc * zc).sqrt();
            let a = i as f64 * 2.399_963;
            let n = [r * a.cos(), r * a.sin(), zc];
            let [x, y, z] = n;
            let b = [
                1.0,
                x,
                y,
                z,
                x * y,
                x * z,
                y * z,
                x * x - y * y,
                3.0 * z * z - 1.0,
            ];
            let got = shade(&sh, n, &k);
            for c in 0..3 {
                let expect: f64 = (0..9).map(|j| sh[j][c] * b[j] * want[j]).sum();
                assert!((got[c] - expect).abs() <= 1e-6, "normal {i} channel {c}");
            }
        }
    }

    #[test]
    fn a_directional_light_is_its_clamped_cosine_to_within_a_tenth() {
        let k = deca_constants();
        let l = crate::render::mesh::normalize([0.3, 0.8, 0.5]);
        let sh = directional(2.0, l);
        let mut worst: f64 = 0.0;
        for i in 0..400 {
            let zc = 1.0 - 2.0 * (i as f64 + 0.5) / 400.0;
            let r = (1.0 - zc * zc).sqrt();
            let a = i as f64 * 2.399_963;
            let n = [r * a.cos(), r * a.sin(), zc];
            let want = 2.0 * (n[0] * l[0] + n[1] * l[1] + n[2] * l[2]).max(0.0);
            let got = shade(&sh, n, &k);
            assert!(got[0] >= -0.04 * 2.0 - 1e-9, "normal {i}: {}", got[0]);
            worst = worst.max((got[0] - want).abs());
        }
        assert!(worst <= 0.1 * 2.0 && worst > 0.05, "worst {worst}");
        // Facing the light: 1.0625 × d (the order-2 truncation's known excess).
        let s = shade(&sh, l, &k)[1];
        assert!((s - 2.0 * 1.0625).abs() < 1e-9, "{s}");
    }

    #[test]
    fn presets_shade_a_frontal_normal_near_one_and_bad_specs_are_refused() {
        let k = deca_constants();
        let s = shade(
            &ShSpec::default().coefficients().unwrap(),
            [0.0, 0.0, 1.0],
            &k,
        );
        assert!((0.9..1.05).contains(&s[0]), "{s:?}");
        let a = shade(
            &ShSpec::Preset("ambient".into()).coefficients().unwrap(),
            [1.0, 0.0, 0.0],
            &k,
        );
        assert!((a[1] - 1.0).abs() < 1e-12);
        // The ceiling light: the brow above the eye lit more than the jaw's underside.
        let room = ShSpec::Preset("room".into()).coefficients().unwrap();
        let up = shade(&room, crate::render::mesh::normalize([0.0, 0.6, 0.8]), &k);
        let down = shade(&room, crate::render::mesh::normalize([0.0, -0.8, 0.6]), &k);
        let front = shade(&room, [0.0, 0.0, 1.0], &k);
        assert!(
            up[0] > 0.9 && (0.05..0.2).contains(&down[0]),
            "{up:?} {down:?}"
        );
        assert!((front[0] - 0.50).abs() < 0.01, "{front:?}");
        assert!(ShSpec::Preset("sunset".into()).coefficients().is_err());
        assert!(
            ShSpec::Coefficients(vec![[0.0; 3]; 4])
                .coefficients()
                .is_err()
        );
    }
}
