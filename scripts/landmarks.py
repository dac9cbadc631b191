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
"""

import argparse
import os
import sys
import tempfile


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("photo", help="an RGB or grey photo with one face (PNG or JPEG)")
    ap.add_argument("--out", required=True, help="the landmarks CSV to write")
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
    try:
        img = np.asarray(Image.open(args.photo).convert("RGB"))
    except OSError as e:
        print(f"{args.photo}: not an image: {e}", file=sys.stderr)
        return 2
    h, w = img.shape[:2]
    with mp.solutions.face_mesh.FaceMesh(
        static_image_mode=True, max_num_faces=1, refine_landmarks=False
    ) as fm:
        res = fm.process(img)
    if not res.multi_face_landmarks:
        print(f"{args.photo}: no face found", file=sys.stderr)
        return 2
    pts = res.multi_face_landmarks[0].landmark
    if len(pts) != 468:
        print(f"{args.photo}: {len(pts)} landmarks, expected 468", file=sys.stderr)
        return 2
    rows = ["index,x,y,z"]
    rows += [f"{i},{p.x * w:.4f},{p.y * h:.4f},{p.z * w:.4f}" for i, p in enumerate(pts)]
    out_dir = os.path.dirname(os.path.abspath(args.out))
    with tempfile.NamedTemporaryFile("w", dir=out_dir, delete=False, suffix=".tmp") as f:
        f.write("\n".join(rows) + "\n")
        tmp = f.name
    os.replace(tmp, args.out)
    print(f"{args.out}: 468 landmarks of a {w}x{h} photo")
    return 0


if __name__ == "__main__":
    sys.exit(main())
