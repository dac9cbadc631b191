//! The mesh posed as the photo's face: a similarity (scale, rotation, translation) from the mesh
//! (centimetres) to the landmarks (pixels), the least-squares fit of Umeyama (1991). Under an
//! orthographic camera, as DECA's, that is the weak-perspective pose: x_img = c + s · (R·X + t)_x,
//! y_img = c − s · (R·X + t)_y, with c the photo's centre and s pixels per centimetre.

use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

use crate::error::{Error, Result};
use crate::render::pose::{Mat3, Pose};

/// The fitted pose.
#[derive(Debug, Clone, Serialize)]
pub struct Fit {
    /// Pixels per centimetre (the orthographic camera's scale).
    pub px_per_cm: f64,
    /// Yaw, pitch, roll and the translation (cm) as the renderer poses the mesh, relative to
    /// the photo's centre.
    pub pose: Pose,
    /// R of the pose.
    pub rotation: Mat3,
    /// Root-mean-square distance of the fitted, projected vertices to the landmarks (x, y),
    /// pixels: how far the face is from the mesh's shape.
    pub rms_px: f64,
}

/// The landmark (x, y down, z smaller-closer) as a point in the camera's frame (x right, y up,
/// z toward the camera), pixels from the photo's centre.
pub fn camera_point(p: [f64; 3], width: f64, height: f64) -> Vector3<f64> {
    Vector3::new(p[0] - width / 2.0, height / 2.0 - p[1], -p[2])
}

/// Yaw, pitch and roll of R = Rz(roll) · Rx(pitch) · Ry(yaw) (`Pose::rotation`'s order).
pub fn angles(r: &Mat3) -> (f64, f64, f64) {
    let pitch = r[2][1].clamp(-1.0, 1.0).asin();
    let yaw = (-r[2][0]).atan2(r[2][2]);
    let roll = (-r[0][1]).atan2(r[1][1]);
    (yaw.to_degrees(), pitch.to_degrees(), roll.to_degrees())
}

/// The largest RMS distance, in the mesh's centimetres, between landmarks and the fitted mesh
/// that still counts as a fit: about a tenth of a face's width. MediaPipe's landmarks of the
/// sample photo are 0.59 cm off (an expression and MediaPipe's own error).
pub const MAX_RMS_CM: f64 = 1.5;

/// Fit the similarity taking `mesh` positions to `landmarks` in a `width`×`height` photo.
/// A mirrored face (the best fit needs a reflection) is an error naming it.
pub fn fit(mesh: &[[f64; 3]], landmarks: &[[f64; 3]], width: f64, height: f64) -> Result<Fit> {
    if mesh.len() != landmarks.len() || mesh.len() < 4 {
        return Err(Error::invalid(
            "landmarks",
            format!(
                "one per mesh vertex ({}), got {}",
                mesh.len(),
                landmarks.len()
            ),
        ));
    }
    let n = mesh.len() as f64;
    let xs: Vec<Vector3<f64>> = mesh
        .iter()
        .map(|p| Vector3::new(p[0], p[1], p[2]))
        .collect();
    let qs: Vec<Vector3<f64>> = landmarks
        .iter()
        .map(|&p| camera_point(p, width, height))
        .collect();
    let mx = xs.iter().sum::<Vector3<f64>>() / n;
    let mq = qs.iter().sum::<Vector3<f64>>() / n;
    let var_x = xs.iter().map(|x| (x - mx).norm_squared()).sum::<f64>() / n;
    let cov = xs
        .iter()
        .zip(&qs)
        .map(|(x, q)| (q - mq) * (x - mx).transpose())
        .sum::<Matrix3<f64>>()
        / n;
    let svd = cov.svd(true, true);
    let (u, vt) = match (svd.u, svd.v_t) {
        (Some(u), Some(vt)) => (u, vt),
        _ => return Err(Error::Internal("SVD of the landmark covariance".into())),
    };
    if u.determinant() * vt.determinant() < 0.0 {
        return Err(Error::invalid(
            "landmarks",
            "a face as MediaPipe orders it; these are mirrored (left and right swapped, or the photo flipped after the landmarks were taken)",
        ));
    }
    let r = u * vt;
    let scale = svd.singular_values.sum() / var_x;
    if !(scale.is_finite() && scale > 1e-6) {
        return Err(Error::invalid(
            "landmarks",
            "points spread over the face; these collapse to a point",
        ));
    }
    let t = mq - scale * r * mx;
    let rotation: Mat3 = std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)]));
    let (yaw_deg, pitch_deg, roll_deg) = angles(&rotation);
    let rms_px = (xs
        .iter()
        .zip(&qs)
        .map(|(x, q)| {
            let p = scale * r * x + t;
            (p.x - q.x).powi(2) + (p.y - q.y).powi(2)
        })
        .sum::<f64>()
        / n)
        .sqrt();
    let rms_cm = rms_px / scale;
    if rms_cm.is_nan() || rms_cm > MAX_RMS_CM {
        return Err(Error::invalid(
            "landmarks",
            format!(
                "points the face mesh fits: after the best rotation, scale and shift they are {rms_cm:.2} cm (RMS) off the mesh, over {MAX_RMS_CM} cm (the sample photo's MediaPipe landmarks: 0.59 cm); not a face, or one MediaPipe got wrong"
            ),
        ));
    }
    Ok(Fit {
        px_per_cm: scale,
        pose: Pose {
            yaw_deg,
            pitch_deg,
            roll_deg,
            t_cm: [t.x / scale, t.y / scale, t.z / scale],
        },
        rotation,
        rms_px,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_invert_the_pose_rotation() {
        let p = Pose {
            yaw_deg: 23.0,
            pitch_deg: -11.0,
            roll_deg: 7.5,
            t_cm: [0.0; 3],
        };
        let (y, pi, r) = angles(&p.rotation());
        assert!((y - 23.0).abs() < 1e-9 && (pi + 11.0).abs() < 1e-9 && (r - 7.5).abs() < 1e-9);
    }

    #[test]
    fn recovers_a_known_similarity_and_refuses_a_mirror() {
        let mesh: Vec<[f64; 3]> = (0..50)
            .map(|i| {
                let a = i as f64 * 0.7;
                [a.sin() * 5.0, a.cos() * 7.0, (a * 1.3).sin() * 3.0]
            })
            .collect();
        let pose = Pose {
            yaw_deg: 15.0,
            pitch_deg: 5.0,
            roll_deg: -4.0,
            t_cm: [0.5, -0.3, 0.0],
        };
        let r = pose.rotation();
        let s = 12.0;
        let (w, h) = (300.0, 240.0);
        let lm: Vec<[f64; 3]> = mesh
            .iter()
            .map(|&x| {
                let p = pose.apply(&r, x);
                [w / 2.0 + s * p[0], h / 2.0 - s * p[1], -s * p[2]]
            })
            .collect();
        let f = fit(&mesh, &lm, w, h).unwrap();
        assert!((f.px_per_cm - s).abs() < 1e-9, "{}", f.px_per_cm);
        assert!((f.pose.yaw_deg - 15.0).abs() < 1e-7 && (f.pose.roll_deg + 4.0).abs() < 1e-7);
        assert!((f.pose.t_cm[0] - 0.5).abs() < 1e-9 && f.rms_px < 1e-9);
        let mirrored: Vec<[f64; 3]> = lm.iter().map(|p| [w - p[0], p[1], p[2]]).collect();
        let err = fit(&mesh, &mirrored, w, h).unwrap_err().to_string();
        assert!(err.contains("mirrored"), "{err}");
        // Points 3 cm off this shape each way fit no similarity.
        let shuffled: Vec<[f64; 3]> = lm
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let a = i as f64 * 2.39;
                [p[0] + 3.0 * s * a.sin(), p[1] + 3.0 * s * a.cos(), p[2]]
            })
            .collect();
        let err = fit(&mesh, &shuffled, w, h).unwrap_err().to_string();
        assert!(
            err.contains("the face mesh fits") && err.contains("cm"),
            "{err}"
        );
    }
}
