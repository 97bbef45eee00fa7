#!/usr/bin/env python3
"""Opens every kind of cloud file `lhd-replay export` writes with two independent readers,
PCL's (the pcl-tools programs) and Open3D's, and compares each point with the log it came from.

Not part of CI: neither reader is installed by scripts/setup.sh. Run it by hand after a build:

    apt-get install pcl-tools            # PCL 1.13 on Debian 12
    python3 -m venv /tmp/o3d && /tmp/o3d/bin/pip install open3d   # Open3D needs libusb-1.0-0
    /tmp/o3d/bin/python scripts/check-cloud-exports.py

It makes three logs (the PCL fixtures as a scan folder, an Ouster frame with intensity, 0.3 s of
the simulator with roles), exports each in the five formats and checks, for every file:
PCL reads it (pcl_convert_pcd_ascii_binary for PCD, pcl_ply2pcd for PLY) and Open3D reads it
(open3d.t.io.read_point_cloud), with the same number of points and the same x, y, z (float32,
bit for bit) as the log's point_cloud_t, decoded here from the log's bytes; intensity too where
the reader exposes it. Exits non-zero on any difference and prints one line per file.
"""

import os
import struct
import subprocess
import sys
import tempfile

import numpy as np
import open3d as o3d

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "debug")
FORMATS = ["ply", "ply-binary", "pcd", "pcd-binary", "pcd-compressed"]


def run(*args):
    subprocess.run(args, check=True, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def log_clouds(path):
    """The point_cloud_t messages of an LCM log, decoded by hand (big-endian LCM encoding)."""
    b = open(path, "rb").read()
    off, out = 0, []
    while off + 28 <= len(b):
        sync, _num, _ts, clen, dlen = struct.unpack(">IqqII", b[off:off + 28])
        assert sync == 0xEDA1DA01
        data = b[off + 28 + clen:off + 28 + clen + dlen]
        off += 28 + clen + dlen
        p = 8 + 16  # fingerprint, utime, seq
        (slen,) = struct.unpack(">i", data[p:p + 4])
        p += 4 + slen
        (n,) = struct.unpack(">i", data[p:p + 4])
        p += 4
        xyz = np.frombuffer(data[p:p + 12 * n], dtype=">f4").reshape(3, n).T.astype(np.float32)
        p += 12 * n
        (ni,) = struct.unpack(">i", data[p:p + 4])
        p += 4
        inten = np.frombuffer(data[p:p + 4 * ni], dtype=">f4").astype(np.float32) if ni else None
        out.append((xyz, inten))
    return out


def pcl_ascii(path, tmp):
    """PCL reads `path` and writes it back as ASCII PCD with 9 digits: returns (fields, rows)."""
    out = os.path.join(tmp, "pcl_out.pcd")
    if path.endswith(".ply"):
        mid = os.path.join(tmp, "pcl_mid.pcd")
        run("pcl_ply2pcd", "-format", "1", path, mid)
        path = mid
    run("pcl_convert_pcd_ascii_binary", path, out, "0", "9")
    text = open(out).read()
    head, body = text.split("DATA ascii\n")
    fields = next(l for l in head.splitlines() if l.startswith("FIELDS")).split()[1:]
    rows = np.array([[float(v) for v in l.split()] for l in body.splitlines() if l.strip()])
    return fields, rows.reshape(-1, len(fields))


def main():
    bad = 0
    with tempfile.TemporaryDirectory() as tmp:
        logs = {
            "pcl": ["lidar-publisher", "--scans", "tests/data/pcl"],
            "ouster": ["ouster-publisher", "--metadata", "tests/data/ouster/OS-1-32-G_v2.1.1_1024x10.json",
                       "--pcap", "tests/data/ouster/OS-1-32-G_v2.1.1_1024x10.pcap"],
            "sim": ["lidar-publisher", "--with-roles", "--duration", "0.3"],
        }
        for name, cmd in logs.items():
            log = os.path.join(tmp, name + ".lcmlog")
            run(os.path.join(BIN, cmd[0]), *cmd[1:], "--out", log)
            want = log_clouds(log)
            for fmt in FORMATS:
                d = os.path.join(tmp, f"{name}-{fmt}")
                run(os.path.join(BIN, "lhd-replay"), "export", log, "--out", d, "--cloud-format", fmt,
                    "--channels", "LIDAR_POINTS")
                ext = "ply" if fmt.startswith("ply") else "pcd"
                for k, (xyz, inten) in enumerate(want):
                    f = os.path.join(d, f"LIDAR_POINTS_{k:06}.{ext}")
                    problems = []
                    # Open3D.
                    pc = o3d.t.io.read_point_cloud(f)
                    pos = pc.point.positions.numpy().astype(np.float32)
                    if pos.shape != xyz.shape or not np.array_equal(pos, xyz):
                        problems.append(f"Open3D: {pos.shape} points, {xyz.shape} expected or different values")
                    if inten is not None and "intensity" in pc.point:
                        oi = pc.point["intensity"].numpy().reshape(-1)
                        if not np.array_equal(oi.astype(np.float32), inten):
                            problems.append("Open3D: intensity differs")
                    # PCL.
                    fields, rows = pcl_ascii(f, tmp)
                    ix = [fields.index(c) for c in "xyz"]
                    got = rows[:, ix].astype(np.float32) if len(rows) else np.zeros((0, 3), np.float32)
                    if got.shape != xyz.shape or not np.array_equal(got, xyz):
                        problems.append(f"PCL: {got.shape} points or different values (fields {fields})")
                    if inten is not None and "intensity" in fields:
                        if not np.array_equal(rows[:, fields.index("intensity")].astype(np.float32), inten):
                            problems.append("PCL: intensity differs")
                    status = "ok" if not problems else "FAIL " + "; ".join(problems)
                    bad += bool(problems)
                    print(f"{name:6} {fmt:14} cloud {k} ({len(xyz)} points): {status}")
    print(f"{'all files read identically by PCL and Open3D' if bad == 0 else f'{bad} files differ'}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
