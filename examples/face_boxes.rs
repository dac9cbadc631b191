//! The face box `rppg` crops a video by, from its mask (ours) and from the SeetaFace detector
//! (a real video's), on frame 0 of each video folder given: their sides and centres, so the
//! crop a network trained on mask boxes sees can be compared with the one a real video gets.
//! Usage: cargo run --release --example face_boxes -- VIDEO_DIR...
use biofacenet::photo::detect::largest_face;
use biofacenet::rppg::data::mask_bbox;

fn main() {
    println!(
        "video,w,h,mask_w,mask_h,det_w,det_h,det_side_over_mask_side,dx_over_side,dy_over_side"
    );
    for d in std::env::args().skip(1) {
        let dir = std::path::Path::new(&d);
        let img = match image::open(dir.join("frames/frame_00000.png")) {
            Ok(i) => i.to_rgb8(),
            Err(e) => {
                eprintln!("{d}: {e}");
                continue;
            }
        };
        let (w, h) = (img.width() as usize, img.height() as usize);
        let m = image::open(dir.join("mask.png")).map(|m| m.to_luma8());
        let mb = m.ok().and_then(|m| {
            let b: Vec<bool> = m.as_raw().iter().map(|&v| v > 127).collect();
            mask_bbox(&b, w, h)
        });
        let f = largest_face(img.as_raw(), w, h);
        match (mb, f) {
            (Some((x0, y0, x1, y1)), Some(f)) => {
                let ms = (x1 - x0).max(y1 - y0) as f64;
                let ds = f.width.max(f.height) as f64;
                let (mcx, mcy) = ((x0 + x1) as f64 / 2.0, (y0 + y1) as f64 / 2.0);
                let (dcx, dcy) = (
                    f.x as f64 + f.width as f64 / 2.0,
                    f.y as f64 + f.height as f64 / 2.0,
                );
                println!(
                    "{d},{w},{h},{},{},{},{},{:.3},{:.3},{:.3}",
                    x1 - x0,
                    y1 - y0,
                    f.width,
                    f.height,
                    ds / ms,
                    (dcx - mcx) / ms,
                    (dcy - mcy) / ms
                );
            }
            (mb, f) => println!(
                "{d},{w},{h},mask {:?},detector {:?}",
                mb,
                f.map(|f| f.corners())
            ),
        }
    }
}
