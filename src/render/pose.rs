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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HeadMotion {
    pub step_deg: f64,
    pub max_deg: f64,
    pub step_cm: f64,
    pub max_cm: f64,
}

impl Default for HeadMotion {
    fn default() -> Self {
        Self {
            step_deg: 0.15,
            max_deg: 8.0,
            step_cm: 0.02,
            max_cm: 1.0,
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

/// `frames` poses from the neutral one; each frame adds a step to the previous pose. The same
/// seed gives the same walk.
pub fn walk(motion: Option<&HeadMotion>, frames: usize, seed: u64) -> Vec<Pose> {
    let Some(m) = motion else {
        return vec![Pose::default(); frames];
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0068_6561_645f_706f);
    let mut p = Pose::default();
    (0..frames)
        .map(|k| {
            if k > 0 {
                p.yaw_deg = reflect(p.yaw_deg + m.step_deg * normal(&mut rng), m.max_deg);
                p.pitch_deg = reflect(p.pitch_deg + m.step_deg * normal(&mut rng), m.max_deg);
                p.roll_deg = reflect(p.roll_deg + m.step_deg * normal(&mut rng), m.max_deg);
                for t in &mut p.t_cm {
                    *t = reflect(*t + m.step_cm * normal(&mut rng), m.max_cm);
                }
            }
            p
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
}
