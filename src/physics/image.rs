//! Image formation (PHYSICS.md §5): raw = Σ_λ E·R·S_c, white balance by the light colour,
//! XYZ = T·wb, linear sRGB = max(0, M·XYZ). Scalar f64 reference of the decoder's last stages.

use super::camera::Rgb;

/// XYZ → linear sRGB (IEC 61966-2-1, D65), as the original `fromRawTosRGB.m`.
pub const XYZ_TO_SRGB: [[f64; 3]; 3] = [
    [3.2406, -1.5372, -0.4986],
    [-0.9689, 1.8758, 0.0415],
    [0.0557, -0.2040, 1.0570],
];

/// One pixel through the image-formation stages.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Pixel {
    pub raw: [f64; 3],
    pub white_balanced: [f64; 3],
    pub linear_srgb: [f64; 3],
}

/// lightcolour_c = Σ_λ E(λ)·S_c(λ).
pub fn light_colour(e: &[f64], s: &Rgb<Vec<f64>>) -> [f64; 3] {
    std::array::from_fn(|c| e.iter().zip(&s[c]).map(|(a, b)| a * b).sum())
}

pub fn mat3_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

/// Render one pixel of reflectance `r` under light `e` seen by camera `s` with matrix `t`.
pub fn render_pixel(r: &[f64], e: &[f64], s: &Rgb<Vec<f64>>, t: &[[f64; 3]; 3]) -> Pixel {
    let raw: [f64; 3] = std::array::from_fn(|c| (0..r.len()).map(|k| e[k] * r[k] * s[c][k]).sum());
    let lc = light_colour(e, s);
    let white_balanced: [f64; 3] = std::array::from_fn(|c| raw[c] / lc[c]);
    let xyz = mat3_vec(t, white_balanced);
    let linear_srgb = mat3_vec(&XYZ_TO_SRGB, xyz).map(|v| v.max(0.0));
    Pixel {
        raw,
        white_balanced,
        linear_srgb,
    }
}

/// The exact sRGB transfer function (encoded [0,1] → linear).
pub fn srgb_to_linear(v: f64) -> f64 {
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear → sRGB encoded.
pub fn linear_to_srgb(v: f64) -> f64 {
    let v = v.clamp(0.0, 1.0);
    if v <= 0.0031308 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// Linear → the 8-bit sRGB code, `round(255 · linear_to_srgb(v))`, without a `powf`: the 255
/// linear values where the code steps up, each found by bisection on the exact transfer
/// function, and a 4096-bucket index into them, so the code is the formula's to the last bit.
pub fn linear_to_srgb8(v: f64) -> u8 {
    const BUCKETS: usize = 4096;
    struct Steps {
        at: Vec<f64>,
        first: Vec<u8>,
    }
    static STEPS: std::sync::OnceLock<Steps> = std::sync::OnceLock::new();
    let s = STEPS.get_or_init(|| {
        let code = |v: f64| (linear_to_srgb(v) * 255.0).round();
        let at: Vec<f64> = (1..=255)
            .map(|c| {
                // The least v in [0, 1] (bit patterns of non-negative f64s are ordered) with
                // code(v) ≥ c.
                let (mut lo, mut hi) = (0u64, 1f64.to_bits());
                while hi - lo > 1 {
                    let mid = lo + (hi - lo) / 2;
                    if code(f64::from_bits(mid)) >= c as f64 {
                        hi = mid;
                    } else {
                        lo = mid;
                    }
                }
                f64::from_bits(hi)
            })
            .collect();
        let first = (0..BUCKETS)
            .map(|b| at.partition_point(|&t| t <= b as f64 / BUCKETS as f64) as u8)
            .collect();
        Steps { at, first }
    });
    if v.is_nan() || v <= 0.0 {
        return 0;
    }
    let bucket = ((v * BUCKETS as f64) as usize).min(BUCKETS - 1);
    let mut c = s.first[bucket] as usize;
    while c < 255 && s.at[c] <= v {
        c += 1;
    }
    c as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_perfect_white_reflector_maps_to_the_d65_white() {
        let e = vec![1.0 / 3.0; 3];
        let s: Rgb<Vec<f64>> = [
            vec![1.0, 0.0, 0.0],
            vec![0.0, 1.0, 0.0],
            vec![0.0, 0.0, 1.0],
        ];
        let t = [[0.2, 0.1, 0.0253], [0.1, 0.2, 0.0425], [0.0, 0.0723, 0.3]];
        let p = render_pixel(&[1.0; 3], &e, &s, &t);
        assert_eq!(p.white_balanced, [1.0, 1.0, 1.0]);
        // sRGB of the D65 white (0.3253, 0.3425, 0.3723) is near-neutral.
        let w = mat3_vec(&XYZ_TO_SRGB, [0.3253, 0.3425, 0.3723]);
        assert!((w[0] - w[1]).abs() < 0.01 && (w[1] - w[2]).abs() < 0.01);
    }

    #[test]
    fn the_8_bit_code_table_is_the_formula() {
        let code = |v: f64| (linear_to_srgb(v) * 255.0).round() as u8;
        let mut v = -0.5f64;
        while v < 1.5 {
            assert_eq!(linear_to_srgb8(v), code(v), "at {v}");
            v += 1.0 / 65536.0 * 0.731;
        }
        // On both sides of every step, to the last bit.
        for c in 1..=255u32 {
            let target = c as f64 / 255.0 - 0.5 / 255.0;
            let mut t = srgb_to_linear(target);
            for _ in 0..4 {
                for u in [
                    f64::from_bits(t.to_bits() - 1),
                    t,
                    f64::from_bits(t.to_bits() + 1),
                ] {
                    assert_eq!(linear_to_srgb8(u), code(u), "at {u:e}");
                }
                t = f64::from_bits(t.to_bits() + 1);
            }
        }
        assert_eq!(linear_to_srgb8(f64::NAN), 0);
    }

    #[test]
    fn srgb_transfer_round_trips() {
        for i in 0..=100 {
            let v = i as f64 / 100.0;
            assert!((linear_to_srgb(srgb_to_linear(v)) - v).abs() < 1e-12);
        }
    }
}
