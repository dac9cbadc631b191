//! A photo's face landmarks: MediaPipe Face Mesh's 468 points, landmark i being vertex i of
//! the embedded mesh. The CSV `scripts/landmarks.py` writes: a header `index,x,y,z`, then one
//! row per landmark in order; x, y in pixels (y down, the photo's top-left corner at 0, 0), z
//! relative depth in pixels (smaller is closer to the camera).

use std::path::Path;

use crate::error::{Error, Result};

/// MediaPipe Face Mesh's landmark count (without iris refinement) and the mesh's vertex count.
pub const COUNT: usize = 468;

/// One face's landmarks in photo pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct Landmarks {
    pub points: Vec<[f64; 3]>,
}

impl Landmarks {
    /// The points as the rasteriser takes vertices: x, y in pixels, depth the landmarks' z.
    pub fn projected(&self) -> Vec<crate::render::raster::Projected> {
        self.points
            .iter()
            .map(|p| crate::render::raster::Projected {
                x: p[0],
                y: p[1],
                depth: p[2],
            })
            .collect()
    }

    /// Read `path`, checking each point lies inside a `width`×`height` photo.
    pub fn load(path: &Path, width: u32, height: u32) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text, path, width, height)
    }

    /// Read `path`, checking each point lies within `margin` × the side of a `width`×`height`
    /// frame: a video's face may move partly out of the frame (MediaPipe places the landmarks
    /// it cannot see where the face would be).
    pub fn load_within(path: &Path, width: u32, height: u32, margin: f64) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse_within(&text, path, (width, height), margin)
    }

    /// Parse the CSV text (`origin` names it in errors).
    pub fn parse(text: &str, origin: &Path, width: u32, height: u32) -> Result<Self> {
        Self::parse_within(text, origin, (width, height), 0.0)
    }

    /// [`Landmarks::parse`], each point allowed `margin` × the frame's side outside it.
    pub fn parse_within(
        text: &str,
        origin: &Path,
        (width, height): (u32, u32),
        margin: f64,
    ) -> Result<Self> {
        let file = origin.display().to_string();
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        match lines.next() {
            Some((_, h)) if h.trim().replace(' ', "") == "index,x,y,z" => {}
            Some((i, h)) => {
                return Err(Error::data(
                    &file,
                    i + 1,
                    format!("the header `index,x,y,z`, got `{}`", h.trim()),
                ));
            }
            None => return Err(Error::data(&file, 1, "the header `index,x,y,z`")),
        }
        let mut points = Vec::with_capacity(COUNT);
        for (i, line) in lines {
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            if fields.len() != 4 {
                return Err(Error::data(
                    &file,
                    i + 1,
                    format!("4 fields `index,x,y,z`, got {}", fields.len()),
                ));
            }
            if fields[0].parse::<usize>().ok() != Some(points.len()) {
                return Err(Error::data(
                    &file,
                    i + 1,
                    format!("landmark index {}, got `{}`", points.len(), fields[0]),
                ));
            }
            let mut p = [0.0; 3];
            for (c, (name, v)) in ["x", "y", "z"].iter().zip(&fields[1..]).enumerate() {
                p[c] = v
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| {
                        Error::data(
                            &file,
                            i + 1,
                            format!("a finite number for {name}, got `{v}`"),
                        )
                    })?;
            }
            let (mx, my) = (margin * width as f64, margin * height as f64);
            if !(-mx..=width as f64 + mx).contains(&p[0])
                || !(-my..=height as f64 + my).contains(&p[1])
            {
                let within = if margin > 0.0 {
                    format!(
                        " (or within {:.0} % of its side outside it)",
                        margin * 100.0
                    )
                } else {
                    String::new()
                };
                return Err(Error::data(
                    &file,
                    i + 1,
                    format!(
                        "a point inside the {width}×{height} photo{within}, got ({}, {})",
                        p[0], p[1]
                    ),
                ));
            }
            points.push(p);
        }
        if points.len() != COUNT {
            return Err(Error::input(
                origin,
                format!(
                    "{COUNT} landmarks (MediaPipe Face Mesh, one per mesh vertex), got {}",
                    points.len()
                ),
            ));
        }
        Ok(Self { points })
    }

    /// The CSV text of these landmarks (what `load` reads).
    pub fn csv(&self) -> String {
        let mut s = String::from("index,x,y,z\n");
        for (i, p) in self.points.iter().enumerate() {
            s.push_str(&format!("{i},{:.6},{:.6},{:.6}\n", p[0], p[1], p[2]));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(n: usize) -> String {
        let mut s = String::from("index,x,y,z\n");
        for i in 0..n {
            s.push_str(&format!("{i},{},{},0.5\n", 10 + i % 50, 20 + i / 50));
        }
        s
    }

    #[test]
    fn reads_what_it_writes() {
        let l = Landmarks::parse(&rows(COUNT), Path::new("l.csv"), 100, 100).unwrap();
        let again = Landmarks::parse(&l.csv(), Path::new("l.csv"), 100, 100).unwrap();
        assert_eq!(l, again);
    }

    #[test]
    fn names_what_is_wrong() {
        let p = Path::new("l.csv");
        let err = |t: &str| Landmarks::parse(t, p, 100, 100).unwrap_err().to_string();
        assert!(
            err(&rows(467)).contains("468 landmarks"),
            "{}",
            err(&rows(467))
        );
        assert!(err("x,y\n").contains("line 1"));
        let nan = rows(COUNT).replace("\n5,15,20,0.5\n", "\n5,NaN,20,0.5\n");
        assert!(
            err(&nan).contains("line 7") && err(&nan).contains("x"),
            "{}",
            err(&nan)
        );
        let out = rows(COUNT).replace("\n5,15,20,0.5\n", "\n5,150,20,0.5\n");
        assert!(
            err(&out).contains("inside the 100×100 photo"),
            "{}",
            err(&out)
        );
        let order = rows(COUNT).replace("\n5,15,", "\n6,15,");
        assert!(err(&order).contains("landmark index 5"), "{}", err(&order));
    }
}
