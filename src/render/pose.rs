//! Head pose: yaw (about y), pitch (about x) and roll (about z) in degrees, then a translation
//! in centimetres, applied to the mesh about its origin; and the seeded, bounded random walk
//! the paper uses for head motion ("a small random value added to the pose of the previous
//! frame").

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::random::normal;

/// One frame's pose.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Pose {
    pub yaw_deg: f64,
    pub pitch_deg: f64,
    pub roll_deg: f64,
    pub t_cm: [f64; 3],
}

pub type Mat3 = [[f64; 3]; 3];

fn mul(a: &Mat3, b: &Mat3) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

/// R · v.
pub fn rotate(r: &Mat3, v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2])
}

impl Pose {
    /// R = Rz(roll) · Rx(pitch) · Ry(yaw): yaw turns the face toward +x (the viewer's right)
    /// for positive angles, pitch tilts the chin toward the camera, roll turns it in the
    /// image plane.
    pub fn rotation(&self) -> Mat3 {
        let (y, p, r) = (
            self.yaw_deg.to_radians(),
            self.pitch_deg.to_radians(),
            self.roll_deg.to_radians(),
        );
        let ry = [
            [y.cos(), 0.0, y.sin()],
            [0.0, 1.0, 0.0],
            [-y.sin(), 0.0, y.cos()],
        ];
        let rx = [
            [1.0, 0.0, 0.0],
            [0.0, p.cos(), -p.sin()],
            [0.0, p.sin(), p.cos()],
        ];
        let rz = [
            [r.cos(), -r.sin(), 0.0],
            [r.sin(), r.cos(), 0.0],
            [0.0, 0.0, 1.0],
        ];
        mul(&rz, &mul(&rx, &ry))
    }

    /// R · p + t.
    pub fn apply(&self, r: &Mat3, p: [f64; 3]) -> [f64; 3] {
        let q = rotate(r, p);
        [
            q[0] + self.t_cm[0],
            q[1] + self.t_cm[1],
            q[2] + self.t_cm[2],
        ]
    }
}

/// `[render.motion]`: per frame each angle and translation takes a Gaussian step of the given
/// standard deviation, and is held within ± its bound (reflected back inside).
///
/// `smooth_frames` 0 is the paper's walk: each frame's step is drawn afresh, so the head's
/// velocity is white and jitters from frame to frame, as no head does; and a frame difference
/// (what DiffNormalized feeds PhysNet) sees that jitter at every frequency, the pulse's band
/// too. Above 0 the steps are themselves a smooth process (an AR(1) velocity whose correlation
/// time is `smooth_frames`), scaled so that over many frames the head wanders as far as the
/// paper's walk with the same `step_*`: the same reach, without the jitter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HeadMotion {
    pub step_deg: f64,
    pub max_deg: f64,
    pub step_cm: f64,
    pub max_cm: f64,
    pub smooth_frames: f64,
}

impl Default for HeadMotion {
    fn default() -> Self {
        Self {
            step_deg: 0.15,
            max_deg: 8.0,
            step_cm: 0.02,
            max_cm: 1.0,
            smooth_frames: 0.0,
        }
    }
}

/// Reflect `x` into [-m, m].
fn reflect(x: f64, m: f64) -> f64 {
    if m <= 0.0 {
        return 0.0;
    }
    let period = 4.0 * m;
    let y = (x + m).rem_euclid(period);
    if y <= 2.0 * m { y - m } else { 3.0 * m - y }
}

/// One coordinate of the walk: its value and its last step (the velocity, in units a frame).
#[derive(Clone, Copy, Default)]
struct Axis {
    x: f64,
    v: f64,
}

impl Axis {
    /// Step with white noise `xi`: the paper's walk when `a` is 0, else an AR(1) velocity of
    /// coefficient `a` whose stationary spread is `step` · √((1 − a)/(1 + a)), so the sum of
    /// its steps spreads as `step` · √n over n ≫ 1/(1 − a) frames, as the paper's walk does.
    /// A bounce off the bound turns the velocity back.
    fn step(&mut self, xi: f64, step: f64, max: f64, a: f64) {
        // At a = 0 this is step · xi exactly: the paper's walk is the same formula.
        let sd = step * ((1.0 - a) / (1.0 + a)).sqrt();
        self.v = a * self.v + (1.0 - a * a).sqrt() * sd * xi;
        let free = self.x + self.v;
        self.x = reflect(free, max);
        if free.abs() > max {
            self.v = -self.v;
        }
    }
}

/// `frames` poses from the neutral one; each frame adds a step to the previous pose. The same
/// seed gives the same walk.
pub fn walk(motion: Option<&HeadMotion>, frames: usize, seed: u64) -> Vec<Pose> {
    let Some(m) = motion else {
        return vec![Pose::default(); frames];
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0068_6561_645f_706f);
    let a = if m.smooth_frames > 0.0 {
        (-1.0 / m.smooth_frames).exp()
    } else {
        0.0
    };
    // Yaw, pitch, roll, then the translation's x, y, z.
    let mut axes = [Axis::default(); 6];
    (0..frames)
        .map(|k| {
            if k > 0 {
                for (i, ax) in axes.iter_mut().enumerate() {
                    let (step, max) = if i < 3 {
                        (m.step_deg, m.max_deg)
                    } else {
                        (m.step_cm, m.max_cm)
                    };
                    ax.step(normal(&mut rng), step, max, a);
                }
            }
            Pose {
                yaw_deg: axes[0].x,
                pitch_deg: axes[1].x,
                roll_deg: axes[2].x,
                t_cm: [axes[3].x, axes[4].x, axes[5].x],
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotations_are_orthonormal_and_yaw_turns_the_nose_right() {
        let p = Pose {
            yaw_deg: 30.0,
            pitch_deg: -10.0,
            roll_deg: 5.0,
            t_cm: [0.0; 3],
        };
        let r = p.rotation();
        for i in 0..3 {
            for j in 0..3 {
                let d: f64 = (0..3).map(|k| r[i][k] * r[j][k]).sum();
                assert!((d - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
        let yaw = Pose {
            yaw_deg: 20.0,
            ..Pose::default()
        };
        assert!(rotate(&yaw.rotation(), [0.0, 0.0, 1.0])[0] > 0.3);
    }

    #[test]
    fn the_walk_is_seeded_bounded_and_starts_neutral() {
        let m = HeadMotion {
            step_deg: 2.0,
            max_deg: 3.0,
            step_cm: 0.5,
            max_cm: 0.7,
            smooth_frames: 0.0,
        };
        let a = walk(Some(&m), 500, 9);
        assert_eq!(a, walk(Some(&m), 500, 9));
        assert_ne!(a, walk(Some(&m), 500, 10));
        assert_eq!(a[0], Pose::default());
        for p in &a {
            assert!(p.yaw_deg.abs() <= 3.0 && p.roll_deg.abs() <= 3.0);
            assert!(p.t_cm.iter().all(|t| t.abs() <= 0.7));
        }
        assert!(a.iter().any(|p| p.yaw_deg.abs() > 1.0), "it moves");
        assert!(walk(None, 3, 9).iter().all(|p| *p == Pose::default()));
    }

    /// Frame-to-frame steps of yaw over many seeds, and the spread of yaw after `lag` frames.
    fn spreads(m: &HeadMotion, lag: usize) -> (f64, f64) {
        let (mut step2, mut far2, mut n) = (0.0, 0.0, 0.0);
        for seed in 0..200 {
            let w = walk(Some(m), lag + 1, seed);
            step2 += (w[1].yaw_deg - w[0].yaw_deg).powi(2);
            far2 += w[lag].yaw_deg.powi(2);
            n += 1.0;
        }
        ((step2 / n).sqrt(), (far2 / n).sqrt())
    }

    #[test]
    fn a_smooth_walk_reaches_as_far_without_the_frame_to_frame_jitter() {
        let paper = HeadMotion {
            max_deg: 1e9,
            max_cm: 1e9,
            ..HeadMotion::default()
        };
        let smooth = HeadMotion {
            smooth_frames: 15.0,
            ..paper.clone()
        };
        let (ps, pf) = spreads(&paper, 600);
        let (ss, sf) = spreads(&smooth, 600);
        // The paper's walk: 0.15° a frame, 0.15 · √600 = 3.7° after 600 frames.
        assert!(
            (ps - 0.15).abs() < 0.02 && (pf - 3.67).abs() < 0.5,
            "{ps} {pf}"
        );
        // The smooth one: the same reach, its steps √((1 − a)/(1 + a)) = 0.18 as large.
        assert!((sf - 3.67).abs() < 0.6 && ss < 0.05, "{ss} {sf}");
        // Consecutive steps of the smooth walk are correlated as e^(−1/15) = 0.94.
        let w = walk(Some(&smooth), 3000, 1);
        let d: Vec<f64> = w.windows(2).map(|p| p[1].yaw_deg - p[0].yaw_deg).collect();
        let r =
            d.windows(2).map(|x| x[0] * x[1]).sum::<f64>() / d.iter().map(|x| x * x).sum::<f64>();
        assert!((r - 0.936).abs() < 0.03, "{r}");
        // Bounded as the paper's is, and seeded.
        let b = HeadMotion {
            smooth_frames: 15.0,
            step_deg: 1.0,
            max_deg: 2.0,
            ..HeadMotion::default()
        };
        let w = walk(Some(&b), 2000, 4);
        assert!(
            w.iter()
                .all(|p| p.yaw_deg.abs() <= 2.0 && p.pitch_deg.abs() <= 2.0)
        );
        assert_eq!(w, walk(Some(&b), 2000, 4));
    }
}
