//! The picture off the fitted mesh in a photo-anchored video (`anchor`): where it moves (a
//! displacement grid driven by the mesh's border, so the picture beside the face moves as the
//! border does) and how far a re-tone reaches past the mesh's lower outline (the neck).

/// The displacement grid's nodes per side.
pub(crate) const GRID: usize = 33;

/// MediaPipe's face oval: the mesh's border, in order.
pub(crate) const OVAL: [usize; 36] = [
    10, 338, 297, 332, 284, 251, 389, 356, 454, 323, 361, 288, 397, 365, 379, 378, 400, 377, 152,
    148, 176, 149, 150, 136, 172, 58, 132, 93, 234, 127, 162, 21, 54, 103, 67, 109,
];

/// How far a re-tone reaches off the mesh at photo pixel (x, y), 0..1: under the mesh's lower
/// outline at rest (`jaw`: per pixel column, `lower_outline`), so under the chin and under the
/// jaw's sides alike; in the middle 60 % of the mesh's box `b` across (x and y least, then most:
/// the neck is narrower than the face), all of it to 0.4 of the face's height `f` under the
/// outline, fading to none over the next 0.2 of it and over 0.05 of it outside that width;
/// nowhere else (the ears and the hair and room beside the face are left alone).
pub(crate) fn reach(b: [f64; 4], jaw: &[f64], f: f64, x: f64, y: f64) -> f64 {
    let (mid, half) = ((b[0] + b[2]) / 2.0, 0.3 * (b[2] - b[0]));
    let side = ((x - mid).abs() - half).max(0.0) / f;
    let column = if x.is_finite() && x >= 0.0 {
        jaw.get(x as usize).copied().unwrap_or(f64::NAN)
    } else {
        f64::NAN
    };
    let below = (y - column) / f;
    if below.is_nan() || below < 0.0 {
        return 0.0;
    }
    let out = (side / 0.05).max((below - 0.4) / 0.2);
    (1.0 - out).clamp(0.0, 1.0)
}

/// The mesh's lower outline at rest, per pixel column of a `side`-wide frame: the largest y at
/// which any triangle's edge crosses the column's centre (NaN where none does), the lowest
/// point of the projected mesh there.
pub(crate) fn lower_outline(rest_xy: &[[f64; 2]], tris: &[[usize; 3]], side: usize) -> Vec<f64> {
    let mut jaw = vec![f64::NAN; side];
    for t in tris {
        for (i, j) in [(0, 1), (1, 2), (2, 0)] {
            let (a, b) = (rest_xy[t[i]], rest_xy[t[j]]);
            if !a.iter().chain(&b).all(|v| v.is_finite()) {
                continue;
            }
            let (a, b) = if a[0] <= b[0] { (a, b) } else { (b, a) };
            // The columns whose centre k + 0.5 lies in [a.x, b.x].
            let lo = (a[0] - 0.5).ceil().max(0.0) as usize;
            let hi = ((b[0] - 0.5).floor() + 1.0).max(0.0) as usize;
            for (k, jy) in jaw.iter_mut().enumerate().take(hi.min(side)).skip(lo) {
                let y = if b[0] > a[0] {
                    let w = ((k as f64 + 0.5 - a[0]) / (b[0] - a[0])).clamp(0.0, 1.0);
                    a[1] + w * (b[1] - a[1])
                } else {
                    a[1].max(b[1])
                };
                if jy.is_nan() || y > *jy {
                    *jy = y;
                }
            }
        }
    }
    jaw
}

/// The displacement grid (`Anchor::displacement`, nodes `step` pixels apart) bilinearly at
/// frame pixel (x, y).
pub(crate) fn grid_at(grid: &[[f64; 2]], step: f64, x: f64, y: f64) -> [f64; 2] {
    let (gx, gy) = (
        (x / step).clamp(0.0, (GRID - 1) as f64 - 1e-9),
        (y / step).clamp(0.0, (GRID - 1) as f64 - 1e-9),
    );
    let (ix, iy) = (gx as usize, gy as usize);
    let (tx, ty) = (gx - ix as f64, gy - iy as f64);
    let at = |x: usize, y: usize| grid[y * GRID + x];
    std::array::from_fn(|c| {
        (1.0 - ty) * ((1.0 - tx) * at(ix, iy)[c] + tx * at(ix + 1, iy)[c])
            + ty * ((1.0 - tx) * at(ix, iy + 1)[c] + tx * at(ix + 1, iy + 1)[c])
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_re_tone_reaches_the_neck_and_no_further() {
        let (b, f) = ([40.0, 20.0, 80.0, 70.0], 50.0);
        // The outline: the chin at 70 within 5 px of the middle, the jaw rising beyond it.
        let jaw: Vec<f64> = (0..120)
            .map(|x| {
                let x = x as f64 + 0.5;
                if (40.0..=80.0).contains(&x) {
                    70.0 - ((x - 60.0).abs() - 5.0).max(0.0) * 10.0 / 15.0
                } else {
                    f64::NAN
                }
            })
            .collect();
        // Under the chin: all of it to 0.4 of the face's height, half at 0.5, none at 0.6.
        assert_eq!(reach(b, &jaw, f, 60.0, 70.0 + 20.0), 1.0);
        assert!((reach(b, &jaw, f, 60.0, 70.0 + 25.0) - 0.5).abs() < 1e-12);
        assert!(reach(b, &jaw, f, 60.0, 70.0 + 30.0) < 1e-9);
        // Under the jaw's side, above the chin's level: the outline there is at 67.
        assert_eq!(reach(b, &jaw, f, 50.5, 68.0), 1.0);
        assert_eq!(reach(b, &jaw, f, 50.5, 66.0), 0.0);
        // The neck's width: the middle 60 %, fading over 0.05 of the height beyond.
        assert_eq!(reach(b, &jaw, f, 60.0 + 12.0, 75.0), 1.0);
        assert!((reach(b, &jaw, f, 60.0 + 12.0 + 1.25, 75.0) - 0.5).abs() < 1e-9);
        assert_eq!(reach(b, &jaw, f, 60.0 - 12.0 - 2.5, 75.0), 0.0);
        // Beside the face (no outline), above it, and in it (the mesh's own pixels re-tone
        // themselves).
        assert_eq!(reach(b, &jaw, f, 85.0, 75.0), 0.0);
        assert_eq!(reach(b, &jaw, f, 60.0, 19.0), 0.0);
        assert_eq!(reach(b, &jaw, f, 60.0, 45.0), 0.0);
        assert_eq!(reach(b, &jaw, f, 60.0, f64::NAN), 0.0);
        assert_eq!(reach(b, &jaw, f, f64::NAN, 75.0), 0.0);
        assert_eq!(reach(b, &jaw, f, -3.0, 75.0), 0.0);
    }

    #[test]
    fn the_lower_outline_is_the_lowest_edge_crossing_each_column() {
        // A triangle pointing down to (5, 8), and a degenerate one (a vertical sliver) at x 11.5.
        let xy = [
            [0.0, 0.0],
            [10.0, 0.0],
            [5.0, 8.0],
            [11.5, 1.0],
            [11.5, 3.0],
        ];
        let jaw = lower_outline(&xy, &[[0, 1, 2], [3, 4, 3]], 14);
        for (k, want) in [(0, 0.8), (4, 7.2), (5, 7.2), (9, 0.8), (11, 3.0)] {
            assert!((jaw[k] - want).abs() < 1e-12, "column {k}: {}", jaw[k]);
        }
        assert!(jaw[10].is_nan() && jaw[12].is_nan() && jaw[13].is_nan());
    }
}
