//! Face regions in the canonical mesh's UV layout, for the checks a face-appearance user makes
//! by eye: is the blood higher on the lips and cheeks than on the forehead? Each region is the
//! texels within a UV radius of a few landmark vertices (`data/mesh/README.md`'s table).

use serde::Serialize;

use crate::error::Result;
use crate::render::mesh::Mesh;

/// (name, landmark vertices, UV radius).
pub const REGIONS: [(&str, &[usize], f64); 3] = [
    // Forehead centre and the brow ridge's midpoint below it.
    ("forehead", &[151, 9], 0.06),
    // Cheek centres and upper cheeks, both sides.
    ("cheeks", &[205, 425, 50, 280], 0.04),
    // Upper and lower lip (outer), and the lips' sides.
    ("lips", &[0, 17, 37, 267, 84, 314], 0.025),
];

/// A map's mean over each region's masked texels (None where a region has none).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct RegionMeans {
    pub forehead: Option<f64>,
    pub cheeks: Option<f64>,
    pub lips: Option<f64>,
}

/// Vertex i's UV (the first triangle corner that uses it).
fn vertex_uv(mesh: &Mesh, i: usize) -> Option<[f64; 2]> {
    mesh.tris
        .iter()
        .zip(&mesh.uv_tris)
        .find_map(|(t, uv)| (0..3).find(|&c| t[c] == i).map(|c| mesh.uvs[uv[c]]))
}

/// Means of each of `maps` (`n`² UV maps in the canonical layout, texel (x, y) at UV
/// ((x+½)/n, (y+½)/n)) over the `mask`ed texels of each region.
pub fn region_means(maps: &[&[f32]], mask: &[bool], n: usize) -> Result<Vec<RegionMeans>> {
    let mesh = Mesh::canonical()?;
    // Each region's masked texels, found once for all maps.
    let texels: Vec<Vec<usize>> = REGIONS
        .iter()
        .map(|(_, vertices, radius)| {
            let centres: Vec<[f64; 2]> = vertices
                .iter()
                .filter_map(|&i| vertex_uv(&mesh, i))
                .collect();
            (0..n * n)
                .filter(|&k| mask[k])
                .filter(|&k| {
                    let (u, v) = (
                        ((k % n) as f64 + 0.5) / n as f64,
                        ((k / n) as f64 + 0.5) / n as f64,
                    );
                    centres
                        .iter()
                        .any(|c| (c[0] - u).powi(2) + (c[1] - v).powi(2) <= radius * radius)
                })
                .collect()
        })
        .collect();
    let mean = |map: &[f32], ks: &[usize]| {
        (!ks.is_empty()).then(|| ks.iter().map(|&k| map[k] as f64).sum::<f64>() / ks.len() as f64)
    };
    Ok(maps
        .iter()
        .map(|map| RegionMeans {
            forehead: mean(map, &texels[0]),
            cheeks: mean(map, &texels[1]),
            lips: mean(map, &texels[2]),
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regions_sit_where_the_landmark_table_says() {
        let mesh = Mesh::canonical().unwrap();
        let uv = vertex_uv(&mesh, 151).unwrap();
        assert!(
            (uv[0] - 0.5).abs() < 0.01 && (uv[1] - 0.191).abs() < 0.01,
            "{uv:?}"
        );
        // A map that is 1 on the top half of the UV square, 0 below: the forehead is all 1,
        // the lips all 0.
        let n = 64;
        let map: Vec<f32> = (0..n * n)
            .map(|k| if k / n < n / 2 { 1.0 } else { 0.0 })
            .collect();
        let m = region_means(&[&map], &vec![true; n * n], n).unwrap()[0];
        assert_eq!(m.forehead, Some(1.0));
        assert_eq!(m.lips, Some(0.0));
        assert_eq!(
            region_means(&[&map], &vec![false; n * n], n).unwrap()[0].cheeks,
            None
        );
    }
}
