//! Diagnostic: an AVI's frames as `avi::read_avi` decodes them, to a (T, H, W, 3) u8 .npy
//! (`scripts/avi_yuv_check.py` holds them against OpenCV's decode). Usage: avi_frames AVI OUT.npy
use ndarray_npy::WriteNpyExt;
fn main() {
    let mut args = std::env::args().skip(1);
    let (avi, out) = (args.next().expect("AVI"), args.next().expect("OUT.npy"));
    let (w, h, rgb) = biofacenet::video::avi::read_avi(std::path::Path::new(&avi)).expect("avi");
    let t = rgb.len() / (w * h * 3);
    let a = ndarray::Array4::from_shape_vec((t, h, w, 3), rgb).expect("shape");
    a.write_npy(std::fs::File::create(out).expect("out"))
        .expect("npy");
}
