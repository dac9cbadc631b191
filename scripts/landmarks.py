#!/usr/bin/env python3
"""MediaPipe Face Mesh's 468 landmarks of the one face in a photo, as `biofacenet unwrap` reads
them: a CSV with a header `index,x,y,z`, one row per landmark, landmark i being vertex i of the
shipped mesh (`data/mesh/canonical_face_model.obj`).

x and y are pixels (x to the right, y down, the photo's top-left corner at 0, 0); z is
MediaPipe's relative depth scaled like x (`z · width`, pixels): smaller is closer to the camera,
the head's centre near 0.

Optional and never run in CI or tests. Set-up, offline after the install (the legacy
`solutions` API ships its model; the newer Tasks API downloads one at run time):

    python3 -m venv /tmp/mp && /tmp/mp/bin/pip install mediapipe==0.10.14
    /tmp/mp/bin/python scripts/landmarks.py PHOTO --out landmarks.csv
    /tmp/mp/bin/python scripts/landmarks.py --video VIDEO_OR_FRAMES_DIR --out landmarks/

With --video, the face is tracked through the video (MediaPipe's video mode) and each frame's
468 landmarks go to landmarks/frame_NNNNN.csv, what `biofacenet synthesize --video` reads; a
frame with no face stops it (exit 2) and nothing is written.
"""

import argparse
import os
import shutil
import sys
import tempfile


def rows_of(pts, w, h):
    rows = ["index,x,y,z"]
    rows += [f"{i},{p.x * w:.4f},{p.y * h:.4f},{p.z * w:.4f}" for i, p in enumerate(pts)]
    return "\n".join(rows) + "\n"


def photo(args, mp, np, Image) -> int:
    try:
        img = np.asarray(Image.open(args.input).convert("RGB"))
    except OSError as e:
        print(f"{args.input}: not an image: {e}", file=sys.stderr)
        return 2
    h, w = img.shape[:2]
    with mp.solutions.face_mesh.FaceMesh(
        static_image_mode=True, max_num_faces=1, refine_landmarks=False
    ) as fm:
        res = fm.process(img)
    if not res.multi_face_landmarks:
        print(f"{args.input}: no face found", file=sys.stderr)
        return 2
    pts = res.multi_face_landmarks[0].landmark
    if len(pts) != 468:
        print(f"{args.input}: {len(pts)} landmarks, expected 468", file=sys.stderr)
        return 2
    out_dir = os.path.dirname(os.path.abspath(args.out))
    with tempfile.NamedTemporaryFile("w", dir=out_dir, delete=False, suffix=".tmp") as f:
        f.write(rows_of(pts, w, h))
        tmp = f.name
    os.replace(tmp, args.out)
    print(f"{args.out}: 468 landmarks of a {w}x{h} photo")
    return 0


def frames_of(path, np, Image):
    """The RGB frames of a video file (OpenCV) or of a folder of PNG/JPEG frames (name order;
    a synthesized video's folder holds them in frames/)."""
    if os.path.isdir(path):
        d = os.path.join(path, "frames") if os.path.isdir(os.path.join(path, "frames")) else path
        names = sorted(n for n in os.listdir(d) if n.lower().endswith((".png", ".jpg", ".jpeg")))
        for n in names:
            yield np.asarray(Image.open(os.path.join(d, n)).convert("RGB"))
        return
    import cv2

    cap = cv2.VideoCapture(path)
    if not cap.isOpened():
        raise OSError(f"{path}: OpenCV cannot open it as a video")
    ok, frame = cap.read()
    while ok:
        yield cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
        ok, frame = cap.read()


def video(args, mp, np, Image) -> int:
    """One CSV a frame, frame_NNNNN.csv, into the folder --out (written whole or not at all)."""
    parent = os.path.dirname(os.path.abspath(args.out))
    tmp = tempfile.mkdtemp(dir=parent, prefix=".landmarks-")
    count = 0
    try:
        with mp.solutions.face_mesh.FaceMesh(
            static_image_mode=False, max_num_faces=1, refine_landmarks=False
        ) as fm:
            for k, img in enumerate(frames_of(args.input, np, Image)):
                h, w = img.shape[:2]
                res = fm.process(img)
                if not res.multi_face_landmarks:
                    print(f"{args.input}: frame {k}: no face found", file=sys.stderr)
                    return 2
                pts = res.multi_face_landmarks[0].landmark
                with open(os.path.join(tmp, f"frame_{k:05}.csv"), "w") as f:
                    f.write(rows_of(pts, w, h))
                count += 1
        if count == 0:
            print(f"{args.input}: no frames", file=sys.stderr)
            return 2
        if os.path.exists(args.out):
            shutil.rmtree(args.out)
        os.replace(tmp, args.out)
        tmp = None
    except OSError as e:
        print(f"{e}", file=sys.stderr)
        return 2
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    print(f"{args.out}: 468 landmarks in each of {count} frames")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("input", help="a photo with one face (PNG or JPEG); with --video, a video file or a folder of frames")
    ap.add_argument("--out", required=True, help="the landmarks CSV to write; with --video, the folder")
    ap.add_argument("--video", action="store_true", help="track the face through a video: one CSV a frame (frame_NNNNN.csv), what `synthesize --video` reads")
    ap.add_argument("--force", action="store_true", help="overwrite an existing --out")
    args = ap.parse_args()
    if os.path.exists(args.out) and not args.force:
        print(f"{args.out} exists (use --force to overwrite)", file=sys.stderr)
        return 2
    try:
        import mediapipe as mp
        from PIL import Image
        import numpy as np
    except ImportError as e:
        print(f"needs mediapipe==0.10.14 (with Pillow and numpy): {e}", file=sys.stderr)
        return 2
    return (video if args.video else photo)(args, mp, np, Image)


if __name__ == "__main__":
    sys.exit(main())
