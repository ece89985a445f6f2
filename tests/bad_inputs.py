#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""The bad-input table (docs/RELIABILITY.md), run against the real server: every case is sent on
one session, which must get its documented reply (an error with the code and field named, or a
close code) while a second session, opened first, keeps being served after each case; the server
must still answer /healthz at the end. Files go into a data directory of corrupted copies.
Usage: bad_inputs.py SERVER [--markdown FILE] (writes the table). Exit 77 (skip) without
python3-websockets unless CUTAWAY_REQUIRE_DATA is set."""
import asyncio
import gzip
import json
import os
import shutil
import struct
import sys
import tempfile

from cutaway_fixture import Checks, http_status, import_or_skip, start_server, stop_server

websockets = import_or_skip("websockets", "python3-websockets", "bad-input test")

SERVER = sys.argv[1]
markdown = sys.argv[sys.argv.index("--markdown") + 1] if "--markdown" in sys.argv else None
check = Checks()


def nifti(dims=(4, 4, 4), datatype=2, bitpix=8, data=None, vox=352.0, sizeof_hdr=348, magic=b"n+1\0", pixdim=1.0):
    h = bytearray(352)
    struct.pack_into("<i", h, 0, sizeof_hdr)
    struct.pack_into("<8h", h, 40, 3, *dims, 1, 1, 1, 1)
    struct.pack_into("<hh", h, 70, datatype, bitpix)
    struct.pack_into("<8f", h, 76, 1, pixdim, pixdim, pixdim, 1, 1, 1, 1)
    struct.pack_into("<f", h, 108, vox)
    h[344:348] = magic
    n = dims[0] * dims[1] * dims[2] * max(1, bitpix // 8)
    return bytes(h) + (data if data is not None else bytes(n))


def make_files(d):
    w = lambda name, data: open(os.path.join(d, name), "wb").write(data)
    w("good.nii", nifti())
    w("truncated.nii", nifti()[:352 + 10])
    w("short_header.nii", nifti()[:100])
    w("bad_magic.nii", nifti(magic=b"xyz\0"))
    w("overflow_dims.nii", nifti(dims=(32767, 32767, 32767), data=b""))
    w("unknown_type.nii", nifti(datatype=1234, bitpix=8))
    w("nan_float.nii", nifti(datatype=16, bitpix=32, data=struct.pack("<64f", *([float("nan")] * 64))))
    w("zero_spacing.nii", nifti(pixdim=0.0))
    w("vox_offset_past_end.nii", nifti(vox=1e9))
    w("bomb.nii.gz", gzip.compress(nifti(dims=(1024, 1024, 1024), data=b"") + bytes(64 << 20), 9))
    w("corrupt.nii.gz", gzip.compress(nifti())[:40] + b"garbage" * 10)
    w("bad_encoding.nrrd", b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: bzip2\n\n" + bytes(8))
    w("bad_type.nrrd", b"NRRD0004\ntype: quaternion\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n" + bytes(8))
    w("short.nrrd", b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 4 4\nencoding: raw\n\n" + bytes(8))
    w("ascii_overflow.nrrd", b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 1 1\nencoding: ascii\n\n1 1e300\n")
    w("two_dims.nrrd", b"NRRD0004\ntype: uchar\ndimension: 5\nsizes: 2 2 2 2 2\nencoding: raw\n\n" + bytes(32))
    w("missing_raw.mhd", b"ObjectType = Image\nNDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = nothere.raw\n")
    w("bad_element.mha", b"ObjectType = Image\nNDims = 3\nDimSize = 2 2 2\nElementType = MET_STRANGE\nElementDataFile = LOCAL\n" + bytes(8))
    w("traversal.mhd", b"ObjectType = Image\nNDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = ../../../etc/passwd\n")
    w("bad.dat", b"ObjectFileName: nothere.raw\nResolution: 2 2 2\nSliceThickness: 1 1 1\nFormat: UCHAR\n")
    w("bad_format.dat", b"ObjectFileName: good.nii\nResolution: 2 2 2\nSliceThickness: 1 1 1\nFormat: COMPLEX\n")
    w("not_dicom.dcm", b"this is not a DICOM file at all" * 10)
    dcm = bytearray(128) + b"DICM" + b"\x02\x00\x10\x00UI\x14\x001.2.840.10008.1.2.1\x00" + b"\x28\x00\x10\x00US\x02\x00\x04\x00" + \
        b"\xe0\x7f\x10\x00OW\x00\x00\xff\xff\xff\x7f"
    w("lying_length.dcm", bytes(dcm))
    # Files on which GDCM aborts (an assertion) and faults (its RLE codec): its reader process ends,
    # the server does not (tests/fuzz/known/dicom).
    known = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fuzz", "known", "dicom")
    w("gdcm_aborts.dcm", open(os.path.join(known, "gdcm-asserts-itemdelitem.dcm"), "rb").read())
    w("gdcm_faults.dcm", open(os.path.join(known, "gdcm-rle-segv.dcm"), "rb").read())
    w("empty.nii", b"")


REQ = lambda **f: json.dumps(f)
# (what, message to send, expected: ("error", code, field prefix) or ("close", code))
CASES = [
    ("not JSON", "{", ("error", "invalid", "message")),
    ("JSON, not an object", "[1, 2]", ("error", "invalid", "")),
    ("no id", REQ(type="hello", version=1), ("error", "invalid", "")),
    ("id a string", REQ(id="x", type="hello", version=1), ("error", "invalid", "")),
    ("id negative", REQ(id=-5, type="hello", version=1), ("error", "invalid", "")),
    ("id past 2^53", '{"id": 9007199254740993, "type": "hello", "version": 1}', ("error", "invalid", "")),
    ("unknown type", REQ(id=1, type="format_disk"), ("error", "invalid", "")),
    ("unknown field", REQ(id=1, type="zoom", factor=2, colour="red"), ("error", "invalid", "colour")),
    ("number beyond a double", '{"id": 1, "type": "zoom", "factor": 1e999}', ("error", "invalid", "")),
    ("hello of another version", REQ(id=1, type="hello", version=99), ("error", "invalid", "version")),
    ("zoom 0", REQ(id=1, type="zoom", factor=0), ("error", "invalid", "factor")),
    ("zoom negative", REQ(id=1, type="zoom", factor=-3), ("error", "invalid", "factor")),
    ("zoom a string", REQ(id=1, type="zoom", factor="big"), ("error", "invalid", "factor")),
    ("orbit 1000 degrees", REQ(id=1, type="orbit", azimuth=1000, elevation=0), ("error", "invalid", "azimuth")),
    ("pan 1e9 view heights", REQ(id=1, type="pan", dx=1e9, dy=0), ("error", "invalid", "dx")),
    ("size 0", REQ(id=1, type="size", width=0, height=10), ("error", "invalid", "width")),
    ("size 100000", REQ(id=1, type="size", width=100000, height=10), ("error", "invalid", "width")),
    ("device pixel ratio 100", REQ(id=1, type="size", width=10, height=10, device_pixel_ratio=100), ("error", "invalid", "device_pixel_ratio")),
    ("window width 0", REQ(id=1, type="window", width=0, level=0), ("error", "invalid", "width")),
    ("quality idle_s 1e6", REQ(id=1, type="quality", idle_s=1e6), ("error", "invalid", "idle_s")),
    ("quality with an unknown preset", REQ(id=1, type="quality", interactive={"preset": "ultra"}), ("error", "invalid", "interactive")),
    ("transfer function preset unknown", REQ(id=1, type="transfer_function", transfer_function={"preset": "CT-Banana"}), ("error", "invalid", "transfer_function.preset")),  # parsed before any volume is needed
    ("layout animation_s 1e9", REQ(id=1, type="layout", layout={}, animation_s=1e9), ("error", "invalid", "animation_s")),
    ("pick outside the view", REQ(id=1, type="pick", x=2, y=0.5), ("error", "invalid", "x")),
    ("ack_frame of a frame never sent", REQ(id=1, type="ack_frame", frame=123456), ("error", "invalid", "frame")),
    ("camera before any volume", REQ(id=1, type="orbit", azimuth=5, elevation=0), ("error", "invalid", "<request>")),
    ("set_scene not an object", REQ(id=1, type="set_scene", scene=5), ("error", "invalid", "scene")),
    ("set_scene with a negative size", REQ(id=1, type="set_scene", scene={"volume": "phantom:16", "size": [-1, 10]}), ("error", "invalid", "scene.size")),
    ("set_scene of a missing volume", REQ(id=1, type="set_scene", scene={"volume": "nothere.nii"}), ("error", "volume", "")),
    ("search_pacs with no PACS", REQ(id=1, type="search_pacs", level="studies"), ("error", "pacs", "<request>")),
    ("a PACS volume on a server without one", REQ(id=1, type="open_volume", name="pacs:1.2.x/3"), ("error", "pacs", "name")),
    ("open a path outside the data directory", REQ(id=1, type="open_volume", name="../../etc/passwd"), ("error", "invalid", "name")),
    ("open an absolute path", REQ(id=1, type="open_volume", name="/etc/hosts"), ("error", "invalid", "name")),
    ("open a file of an unknown format", REQ(id=1, type="open_volume", name="notes.txt"), ("error", "invalid", "name")),
    ("open a missing file", REQ(id=1, type="open_volume", name="nothere.nii"), ("error", "volume", "name")),
    ("phantom of size 0", REQ(id=1, type="open_volume", name="phantom:0"), ("error", "invalid", "name")),
    ("phantom past the budget", REQ(id=1, type="open_volume", name="phantom:2048"), ("error", "volume", "name")),
    ("phantom of a garbled size", REQ(id=1, type="open_volume", name="phantom:12y"), ("error", "invalid", "name")),
] + [(f"open {name}", REQ(id=1, type="open_volume", name=name), ("error", "volume", "name")) for name in [
    "truncated.nii", "short_header.nii", "bad_magic.nii", "overflow_dims.nii", "unknown_type.nii", "nan_float.nii",
    "vox_offset_past_end.nii", "bomb.nii.gz", "corrupt.nii.gz", "bad_encoding.nrrd", "bad_type.nrrd",
    "short.nrrd", "ascii_overflow.nrrd", "two_dims.nrrd", "missing_raw.mhd", "bad_element.mha", "traversal.mhd", "bad.dat",
    "bad_format.dat", "not_dicom.dcm", "lying_length.dcm", "gdcm_aborts.dcm", "gdcm_faults.dcm", "empty.nii"]] + [
    ("a labels map of another size", REQ(id=1, type="open_volume", name="phantom:16", labels="good.nii"), ("error", "invalid", "name")),
    ("a file whose spacing is 0 (read as 1 mm, as NIfTI readers do)", REQ(id=1, type="open_volume", name="zero_spacing.nii"), ("ack",)),
    ("a binary message", b"\x00\x01\x02", ("error", "invalid", "message")),
    ("a text message over 1 MiB", "x" * ((1 << 20) + 10), ("close", 1009)),
]


async def run_cases(port):
    url = f"ws://127.0.0.1:{port}/ws"
    rows = []
    async with websockets.connect(url, max_size=None) as other:
        await other.send(REQ(id=1, type="hello", version=1))
        await other.recv()
        await other.send(REQ(id=2, type="open_volume", name="phantom:16"))
        n = 10
        for what, msg, want in CASES:
            got, ok = "", False
            async with websockets.connect(url, max_size=None) as ws:
                try:
                    await ws.send(msg)
                    while True:
                        r = await asyncio.wait_for(ws.recv(), 30)
                        if isinstance(r, bytes):
                            continue
                        j = json.loads(r)
                        if j.get("type") == "event":
                            continue
                        got = f"{j.get('type')} {j.get('code', '')} {j.get('field', '')}: {j.get('message', '')}"
                        if want[0] == "ack":
                            ok = j.get("type") == "ack"
                        elif want[0] == "error":
                            ok = j.get("type") == "error" and (not want[1] or j.get("code") == want[1]) and \
                                (j.get("field") == "" if want[2] == "<request>" else str(j.get("field", "")).startswith(want[2]))
                        break
                except websockets.ConnectionClosed as e:
                    got = f"closed {e.code}"
                    ok = want[0] == "close" and e.code == want[1]
            # The other session is still served.
            n += 1
            await other.send(REQ(id=n, type="orbit", azimuth=3, elevation=0))
            served = False
            while True:
                r = await asyncio.wait_for(other.recv(), 30)
                if isinstance(r, str) and json.loads(r).get("id") == n:
                    served = json.loads(r).get("type") == "ack"
                    break
            check(ok and served, f"{what}: {got[:150]}" + ("" if served else " (the other session was not served)"))
            rows.append((what, got))
    return rows


tmp = tempfile.mkdtemp(prefix="cutaway-bad-")
data = os.path.join(tmp, "data")
os.makedirs(data)
make_files(data)
open(os.path.join(data, "notes.txt"), "w").write("x")
proc, port = start_server(SERVER, ["--backend", "cpu", "--data", data, "--gpu-memory-budget-mib", "256", "--max-sessions", "64"],
                          os.path.join(tmp, "server.log"))
try:
    if check(port is not None, "the server starts on the data directory of corrupted files"):
        rows = asyncio.run(run_cases(port))
        check(http_status(port, "/healthz") == 200, f"after {len(rows)} bad inputs the server still answers /healthz")
        named = [g for _, g in rows if tmp in g]
        check(not named, f"no reply names the server's folders, only files relative to the data directory ({named[:2]})")
        if markdown:
            with open(markdown, "w") as f:
                f.write("| # | input | reply |\n| ---: | --- | --- |\n")
                for i, (what, got) in enumerate(rows, 1):
                    got = got.replace("|", "\\|").replace(data + "/", "").replace(tmp, "…")
                    f.write(f"| {i} | {what} | {got[:200]} |\n")
finally:
    if port:
        stop_server(proc)
    shutil.rmtree(tmp, ignore_errors=True)
check.finish("bad inputs")
