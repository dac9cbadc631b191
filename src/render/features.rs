//! The face's parts that are not skin, on the canonical mesh's UV layout (v downward; the
//! landmark table in `data/mesh/README.md`): an eyeball in each eye opening (sclera, iris,
//! pupil, darker toward the lids), the mouth opening's dark interior, and the eyebrows, a band
//! between MediaPipe's upper brow landmarks 70, 63, 105, 66, 107 and its lower ones 46, 53, 52,
//! 65, 55 (mirrored for the other brow). Each has its own albedo (linear sRGB, before shading)
//! and no pulse: a face detector sees eyes, brows and a mouth, and the skin mask leaves them out.

use crate::render::mesh::{CANONICAL_EYES, CANONICAL_MOUTH_OPENING};

/// Albedos, linear sRGB: the sclera is not paper white, the iris a mid brown.
pub const SCLERA: [f64; 3] = [0.40, 0.36, 0.32];
pub const IRIS: [f64; 3] = [0.08, 0.04, 0.02];
pub const PUPIL: [f64; 3] = [0.006, 0.006, 0.006];
pub const MOUTH: [f64; 3] = [0.04, 0.012, 0.012];
pub const BROW: [f64; 3] = [0.012, 0.009, 0.007];
pub const LASH: [f64; 3] = [0.01, 0.008, 0.007];

/// Iris and pupil radii in UV units (the iris about 0.4 of the eye opening's width).
const IRIS_R: f64 = 0.030;
const PUPIL_R: f64 = 0.012;

/// One brow's outline: the upper landmarks left to right, then the lower ones right to left.
const BROW_OUTLINE: [(f64, f64); 10] = [
    (0.2296, 0.2995), // 70
    (0.2771, 0.2719), // 63
    (0.3273, 0.2565), // 105
    (0.3831, 0.2558), // 66
    (0.4417, 0.2617), // 107
    (0.4476, 0.3026), // 55
    (0.3859, 0.2814), // 65
    (0.3372, 0.2829), // 52
    (0.2964, 0.2932), // 53
    (0.2578, 0.3145), // 46
];

/// Whether (u, v) is inside a polygon (even-odd rule).
fn inside(poly: &[(f64, f64)], u: f64, v: f64) -> bool {
    let mut c = false;
    let mut j = poly.len() - 1;
    for i in 0..poly.len() {
        let ((xi, yi), (xj, yj)) = (poly[i], poly[j]);
        if (yi > v) != (yj > v) && u < (xj - xi) * (v - yi) / (yj - yi) + xi {
            c = !c;
        }
        j = i;
    }
    c
}

/// Whether (u, v) lies on an eyebrow.
#[inline]
pub fn in_brow(u: f64, v: f64) -> bool {
    if !(0.25..=0.32).contains(&v) || !(0.22..=0.78).contains(&u) || (0.46..=0.54).contains(&u) {
        return false;
    }
    // The brows are mirror images about u = 0.5.
    let u = if u > 0.5 { 1.0 - u } else { u };
    inside(&BROW_OUTLINE, u, v)
}

/// How much of the light reaches the skin at (u, v): the eye sockets (deepest at the inner
/// corners and under the brow) and the nostrils' and mouth corners' creases are shadowed,
/// which a flat SH light cannot do (the mesh has no sockets deep enough). 1 elsewhere.
#[inline]
pub fn occlusion(u: f64, v: f64) -> f64 {
    if !(0.2..=0.8).contains(&u) || !(0.25..=0.75).contains(&v) {
        return 1.0;
    }
    let mut o = 1.0;
    for &(cx, cy, _, _) in &CANONICAL_EYES {
        // The socket: an ellipse a little above and wider than the opening.
        let (dx, dy) = ((u - cx) / 0.10, (v - cy + 0.01) / 0.055);
        o -= SOCKET * (-(dx * dx + dy * dy)).exp();
    }
    // Nostrils and the nose's base.
    for nx in [0.46, 0.54] {
        let (dx, dy) = ((u - nx) / 0.025, (v - 0.60) / 0.015);
        o -= 0.35 * (-(dx * dx + dy * dy)).exp();
    }
    o.max(0.3)
}

/// The eye socket's deepest shadow.
const SOCKET: f64 = 0.55;

/// The albedo of a non-skin part at (u, v), or None where (u, v) is none of them.
pub fn albedo(u: f64, v: f64) -> Option<[f64; 3]> {
    for &(cx, cy, rx, ry) in &CANONICAL_EYES {
        let e = ((u - cx) / rx).powi(2) + ((v - cy) / ry).powi(2);
        if e <= 1.0 {
            let r = ((u - cx).powi(2) + (v - cy).powi(2)).sqrt();
            // The upper lid's lashes: a dark line along the opening's top.
            let base = if (v - cy) / ry < -0.55 {
                LASH
            } else if r <= PUPIL_R {
                PUPIL
            } else if r <= IRIS_R {
                IRIS
            } else {
                SCLERA
            };
            // The lids' shadow: half as bright at the opening's edge.
            let lid = 1.0 - 0.5 * e;
            return Some(base.map(|c| c * lid));
        }
    }
    let (cx, cy, rx, ry) = CANONICAL_MOUTH_OPENING;
    if ((u - cx) / rx).powi(2) + ((v - cy) / ry).powi(2) <= 1.0 {
        return Some(MOUTH);
    }
    in_brow(u, v).then_some(BROW)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eyes_brows_and_mouth_are_where_the_landmarks_put_them() {
        // Each eye's centre is the pupil; the brows lie above the eyes, mirrored.
        // Each eye: the pupil at its centre, the iris around it, the sclera beyond, the lashes
        // along the top, each darker toward the lids (× 1 − e/2, e the opening's ellipse).
        for &(cx, cy, rx, ry) in &CANONICAL_EYES {
            let lid = |du: f64, dv: f64| 1.0 - 0.5 * ((du / rx).powi(2) + (dv / ry).powi(2));
            let near = |a: Option<[f64; 3]>, b: [f64; 3], k: f64| {
                a.is_some_and(|a| (0..3).all(|c| (a[c] - b[c] * k).abs() < 1e-12))
            };
            assert!(near(albedo(cx, cy), PUPIL, 1.0));
            assert!(near(albedo(cx + 0.02, cy), IRIS, lid(0.02, 0.0)));
            assert!(near(albedo(cx + 0.6 * rx, cy), SCLERA, lid(0.6 * rx, 0.0)));
            assert!(near(albedo(cx, cy - 0.9 * ry), LASH, lid(0.0, -0.9 * ry)));
        }
        assert!(in_brow(0.35, 0.27) && in_brow(0.65, 0.27));
        assert!(!in_brow(0.35, 0.382) && !in_brow(0.5, 0.27) && !in_brow(0.35, 0.2));
        assert_eq!(albedo(0.5, 0.695), Some(MOUTH));
        // Cheek, forehead and nose are skin.
        for (u, v) in [(0.32, 0.57), (0.5, 0.15), (0.5, 0.5)] {
            assert_eq!(albedo(u, v), None, "({u}, {v})");
        }
    }
}
