//! The face video's maps at each rendered sample's UV: the skin mask's nearest texel says
//! whether the sample is skin, and a mask-weighted bilinear lookup gives its fmel and fblood.
//! Four samples at a time with AVX2 where the CPU has it, the same operations in the same order
//! as the scalar path, so the same values bit for bit (a test checks).

use crate::video::synthesize::sources::Source;

/// Bilinear lookup of two maps at pixel coordinates (x, y), weighted by the skin mask (so the
/// face's edge takes no colour from outside the mask); None where no neighbour is skin.
#[inline]
fn masked_bilinear2(
    (a, b): (&[f64], &[f64]),
    mask: &[bool],
    n: usize,
    x: f64,
    y: f64,
) -> Option<(f64, f64)> {
    let max = (n - 1) as f64;
    let (x, y) = (x.clamp(0.0, max), y.clamp(0.0, max));
    let (x0, y0) = ((x as usize).min(n - 2), (y as usize).min(n - 2));
    let (tx, ty) = (x - x0 as f64, y - y0 as f64);
    let (mut va, mut vb, mut w) = (0.0, 0.0, 0.0);
    for (dy, dx, wt) in [
        (0, 0, (1.0 - tx) * (1.0 - ty)),
        (0, 1, tx * (1.0 - ty)),
        (1, 0, (1.0 - tx) * ty),
        (1, 1, tx * ty),
    ] {
        // A select rather than a branch (the mask's edges mispredict); adding 0.0 leaves
        // the sums as they were.
        let k = (y0 + dy) * n + x0 + dx;
        let on = mask[k];
        va += if on { wt * a[k] } else { 0.0 };
        vb += if on { wt * b[k] } else { 0.0 };
        w += if on { wt } else { 0.0 };
    }
    (w > 1e-12).then(|| (va / w, vb / w))
}

/// `(x.round().max(0.0) as usize).min(n - 1)` without `round`'s library call (x86-64's
/// baseline has no rounding instruction): the same value for every x, NaN included (0).
#[inline]
fn nearest(x: f64, n: usize) -> usize {
    if x.is_nan() || x < 0.0 {
        return 0;
    }
    if x >= 4_503_599_627_370_496.0 {
        // 2^52 and above every f64 is an integer (`as` saturates past usize).
        return (x as usize).min(n - 1);
    }
    // x − t is exact (t ≤ x < t + 1 and t ≥ x / 2 once x ≥ 1); halves round up, as `round`.
    let t = x as usize;
    (t + usize::from(x - t as f64 >= 0.5)).min(n - 1)
}

/// fmel and fblood at each of `uv` (0 and not `on_skin` where the nearest texel is not skin
/// or no neighbour is), into the three arrays.
pub fn sample_maps(
    source: &Source,
    uv: &[[f64; 2]],
    fmel: &mut Vec<f64>,
    fblood: &mut Vec<f64>,
    on_skin: &mut Vec<bool>,
) {
    fmel.clear();
    fmel.resize(uv.len(), 0.0);
    fblood.clear();
    fblood.resize(uv.len(), 0.0);
    on_skin.clear();
    on_skin.resize(uv.len(), false);
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if source.size >= 2 && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked above).
        done = unsafe { sample_maps_avx2(source, uv, fmel, fblood, on_skin) };
    }
    for i in done..uv.len() {
        if let Some((m, b)) = sample_one(source, uv[i]) {
            (fmel[i], fblood[i], on_skin[i]) = (m, b, true);
        }
    }
}

/// One sample: the scalar path.
#[inline]
fn sample_one(source: &Source, [u, v]: [f64; 2]) -> Option<(f64, f64)> {
    let n = source.size;
    let (x, y) = (u * n as f64 - 0.5, v * n as f64 - 0.5);
    let (xn, yn) = (nearest(x, n), nearest(y, n));
    if !source.mask[yn * n + xn] {
        return None;
    }
    masked_bilinear2((&source.fmel, &source.fblood), &source.mask, n, x, y)
}

/// [`sample_maps`] four at a time; returns how many samples it did. A quad with a NaN
/// coordinate goes to the scalar path (NaN clamps differently in AVX2).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn sample_maps_avx2(
    source: &Source,
    uv: &[[f64; 2]],
    fmel: &mut [f64],
    fblood: &mut [f64],
    on_skin: &mut [bool],
) -> usize {
    use std::arch::x86_64::*;
    const FLOOR: i32 = _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC;
    let n = source.size;
    let (nf, zero, one) = (
        _mm256_set1_pd(n as f64),
        _mm256_setzero_pd(),
        _mm256_set1_pd(1.0),
    );
    let (half, max, last) = (
        _mm256_set1_pd(0.5),
        _mm256_set1_pd((n - 1) as f64),
        _mm256_set1_pd((n - 2) as f64),
    );
    let lanes = |v: __m256d| {
        let mut a = [0f64; 4];
        // SAFETY: four f64s.
        unsafe { _mm256_storeu_pd(a.as_mut_ptr(), v) };
        a
    };
    let quads = uv.len() / 4;
    for q in 0..quads {
        let i = q * 4;
        let p = &uv[i..i + 4];
        let x = _mm256_sub_pd(
            _mm256_mul_pd(_mm256_set_pd(p[3][0], p[2][0], p[1][0], p[0][0]), nf),
            half,
        );
        let y = _mm256_sub_pd(
            _mm256_mul_pd(_mm256_set_pd(p[3][1], p[2][1], p[1][1], p[0][1]), nf),
            half,
        );
        if _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_UNORD_Q>(x, y)) != 0 {
            for l in 0..4 {
                if let Some((m, b)) = sample_one(source, p[l]) {
                    (fmel[i + l], fblood[i + l], on_skin[i + l]) = (m, b, true);
                }
            }
            continue;
        }
        // `nearest`: 0 below 0, else the truncation plus one where the rest is ≥ ½, capped.
        let near = |c: __m256d| {
            let t = _mm256_round_pd::<{ _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC }>(c);
            let up = _mm256_and_pd(_mm256_cmp_pd::<_CMP_GE_OQ>(_mm256_sub_pd(c, t), half), one);
            let r = _mm256_min_pd(_mm256_add_pd(t, up), max);
            lanes(_mm256_and_pd(_mm256_cmp_pd::<_CMP_GE_OQ>(c, zero), r))
        };
        let (xn, yn) = (near(x), near(y));
        // `masked_bilinear2`: clamp, the corner, the fractions, the four weights.
        let (xc, yc) = (
            _mm256_max_pd(_mm256_min_pd(x, max), zero),
            _mm256_max_pd(_mm256_min_pd(y, max), zero),
        );
        let (x0, y0) = (
            _mm256_min_pd(_mm256_round_pd::<FLOOR>(xc), last),
            _mm256_min_pd(_mm256_round_pd::<FLOOR>(yc), last),
        );
        let (tx, ty) = (_mm256_sub_pd(xc, x0), _mm256_sub_pd(yc, y0));
        let (sx, sy) = (_mm256_sub_pd(one, tx), _mm256_sub_pd(one, ty));
        let weights = [
            _mm256_mul_pd(sx, sy),
            _mm256_mul_pd(tx, sy),
            _mm256_mul_pd(sx, ty),
            _mm256_mul_pd(tx, ty),
        ];
        let (x0, y0) = (lanes(x0), lanes(y0));
        let corner: [usize; 4] = std::array::from_fn(|l| y0[l] as usize * n + x0[l] as usize);
        let (mut va, mut vb, mut w) = (zero, zero, zero);
        for (t, wt) in [0, 1, n, n + 1].into_iter().zip(weights) {
            let on = |l: usize| {
                if source.mask[corner[l] + t] {
                    f64::from_bits(u64::MAX)
                } else {
                    0.0
                }
            };
            let on = _mm256_set_pd(on(3), on(2), on(1), on(0));
            let at = |m: &[f64]| {
                _mm256_set_pd(
                    m[corner[3] + t],
                    m[corner[2] + t],
                    m[corner[1] + t],
                    m[corner[0] + t],
                )
            };
            va = _mm256_add_pd(va, _mm256_and_pd(on, _mm256_mul_pd(wt, at(&source.fmel))));
            vb = _mm256_add_pd(vb, _mm256_and_pd(on, _mm256_mul_pd(wt, at(&source.fblood))));
            w = _mm256_add_pd(w, _mm256_and_pd(on, wt));
        }
        let some = lanes(_mm256_cmp_pd::<_CMP_GT_OQ>(w, _mm256_set1_pd(1e-12)));
        let (m, b) = (lanes(_mm256_div_pd(va, w)), lanes(_mm256_div_pd(vb, w)));
        for l in 0..4 {
            if source.mask[yn[l] as usize * n + xn[l] as usize] && some[l].to_bits() != 0 {
                (fmel[i + l], fblood[i + l], on_skin[i + l]) = (m[l], b[l], true);
            }
        }
    }
    quads * 4
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masked_bilinear_ignores_pixels_outside_the_mask() {
        let (a, b) = ([1.0, 100.0, 1.0, 100.0], [2.0, 100.0, 4.0, 100.0]);
        let mask = [true, false, true, false];
        assert_eq!(
            masked_bilinear2((&a, &b), &mask, 2, 0.5, 0.5),
            Some((1.0, 3.0))
        );
        assert_eq!(masked_bilinear2((&a, &b), &[false; 4], 2, 0.5, 0.5), None);
    }

    #[test]
    fn nearest_is_round_then_clamp() {
        let mut xs = vec![
            f64::NAN,
            -1e300,
            -0.7,
            -0.5,
            -0.3,
            -0.0,
            0.0,
            0.49999999999999994,
            0.5,
            1.5,
            2.5,
            126.5,
            127.49999999999999,
            1e19,
            f64::INFINITY,
        ];
        xs.extend((0..20_000).map(|i| i as f64 * 0.0137 - 3.0));
        for x in xs {
            for n in [1usize, 2, 128, 1 << 40] {
                let want = (x.round().max(0.0) as usize).min(n - 1);
                assert_eq!(nearest(x, n), want, "x {x:e}, n {n}");
            }
        }
    }

    #[test]
    fn four_at_a_time_is_the_scalar_lookup_bit_for_bit() {
        let n = 37;
        let source = Source {
            id: "test".into(),
            size: n,
            fmel: (0..n * n)
                .map(|k| 0.05 + 0.4 * ((k * 7) % 101) as f64 / 101.0)
                .collect(),
            fblood: (0..n * n)
                .map(|k| 0.001 + 0.1 * ((k * 13) % 97) as f64 / 97.0)
                .collect(),
            // A ragged mask: a disc with holes.
            mask: (0..n * n)
                .map(|k| {
                    let (x, y) = ((k % n) as f64 - 18.0, (k / n) as f64 - 18.0);
                    x * x + y * y < 200.0 && k % 11 != 0
                })
                .collect(),
            grid: crate::spectra::Grid::paper(),
            light: Vec::new(),
            camera: [Vec::new(), Vec::new(), Vec::new()],
            camera_from: crate::video::synthesize::sources::CameraFrom::Truth,
            describe: serde_json::Value::Null,
        };
        let mut uv: Vec<[f64; 2]> = (0..5003)
            .map(|i| {
                let t = i as f64 * 0.618_034;
                [(t * 1.7).fract() * 1.2 - 0.1, (t * 2.9).fract() * 1.2 - 0.1]
            })
            .collect();
        uv[5] = [f64::NAN, 0.5];
        uv[6] = [0.5, f64::INFINITY];
        uv[7] = [0.5 / n as f64, 1.5 / n as f64];
        let (mut m, mut b, mut on) = (Vec::new(), Vec::new(), Vec::new());
        sample_maps(&source, &uv, &mut m, &mut b, &mut on);
        let mut skin = 0;
        for i in 0..uv.len() {
            let want = sample_one(&source, uv[i]);
            assert_eq!(on[i], want.is_some(), "sample {i}");
            if let Some((wm, wb)) = want {
                assert_eq!(
                    (m[i].to_bits(), b[i].to_bits()),
                    (wm.to_bits(), wb.to_bits())
                );
                skin += 1;
            }
        }
        assert!(skin > 1000 && skin < 4500, "{skin}");
    }
}
