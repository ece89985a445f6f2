#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Saves N still frames of an orbit around a volume:

    protocol/python/examples/orbit.py --url ws://127.0.0.1:8080 --volume ch2better.nii.gz --frames 12 --out orbit/
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from cutaway_client import Client, CutawayError  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--url", default="ws://127.0.0.1:8080")
    p.add_argument("--token")
    p.add_argument("--volume", default="phantom:256")
    p.add_argument("--preset", help="transfer-function preset (default: the server's choice for the volume)")
    p.add_argument("--frames", type=int, default=12)
    p.add_argument("--size", default="512x512", help="WxH")
    p.add_argument("--quality", default="standard", help="quality of the stills (interactive, standard, high)")
    p.add_argument("--elevation", type=float, default=15)
    p.add_argument("--out", default="orbit")
    a = p.parse_args()
    w, h = (int(v) for v in a.size.lower().split("x"))
    os.makedirs(a.out, exist_ok=True)
    try:
        with Client(a.url, token=a.token) as c:
            c.open_volume(a.volume)
            c.size(w, h)
            c.quality(interactive="interactive", still=a.quality, idle_s=0)
            if a.preset:
                c.transfer_function(preset=a.preset)
            for i in range(a.frames):
                c.camera(orbit={"azimuth": 360.0 * i / a.frames, "elevation": a.elevation})
                f = c.still()
                path = os.path.join(a.out, f"frame_{i:03d}.jpg")
                f.save(path)
                hd = f.header
                print(f"{path}: {hd.width}x{hd.height}, render {(hd.render_end_us - hd.render_start_us) / 1000:.1f} ms")
    except CutawayError as e:
        print(f"orbit.py: the server refused {e.field}: {e.message}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
