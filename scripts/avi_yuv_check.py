"""Our AVI reader against OpenCV's on the raw layouts OpenCV's FFmpeg writer makes (fourcc 0 or
IYUV: planar 4:2:0 YUV; RGBA), on 30 frames of smooth random colour and the sample photo.
Prints, per layout, the largest and mean absolute difference between the two decodes (8-bit
RGB) and each decode's mean difference from the frames written.
Usage: python3 scripts/avi_yuv_check.py   (needs opencv-python-headless<5 and numpy)"""
import os, subprocess, sys, tempfile
import cv2
import numpy as np

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
subprocess.run(["cargo", "build", "--release", "--quiet", "--example", "avi_frames"], cwd=root, check=True)
reader = os.path.join(root, "target", "release", "examples", "avi_frames")
rng = np.random.default_rng(0)
photo = cv2.imread(os.path.join(root, "data", "samples", "astronaut.png"))
photo = cv2.resize(photo, (320, 240), interpolation=cv2.INTER_AREA)
frames = [cv2.GaussianBlur(rng.integers(0, 256, (240, 320, 3), dtype=np.uint8), (9, 9), 3) for _ in range(29)]
frames.append(photo)
with tempfile.TemporaryDirectory() as tmp:
    for fourcc in ["\0\0\0\0", "IYUV", "RGBA"]:
        path = os.path.join(tmp, "vid.avi")
        code = 0 if fourcc == "\0\0\0\0" else cv2.VideoWriter_fourcc(*fourcc)
        vw = cv2.VideoWriter(path, code, 30.0, (320, 240))
        for f in frames:
            vw.write(f)
        vw.release()
        cap = cv2.VideoCapture(path)
        theirs = []
        while True:
            ok, f = cap.read()
            if not ok:
                break
            theirs.append(f[:, :, ::-1])
        theirs = np.asarray(theirs, dtype=np.int32)
        subprocess.run([reader, path, os.path.join(tmp, "ours.npy")], check=True)
        ours = np.load(os.path.join(tmp, "ours.npy")).astype(np.int32)
        src = np.asarray([f[:, :, ::-1] for f in frames], dtype=np.int32)
        d = np.abs(ours - theirs)
        name = "fourcc 0" if fourcc.startswith("\0") else fourcc
        print(f"{name}: {len(ours)} frames (OpenCV {len(theirs)}), ours − OpenCV max {d.max()} mean {d.mean():.3f}; "
              f"against the frames written: ours {np.abs(ours - src).mean():.3f}, OpenCV {np.abs(theirs - src).mean():.3f}")
