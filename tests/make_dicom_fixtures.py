#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 The Cutaway Authors
"""Makes the DICOM series the reader's tests open, from Debian's packaged files only.

From python3-pydicom's CT5N (5 CT slices, 2.5 mm, intercept -1024, stored descending): the series
itself, and copies that break one rule each (a slice moved within and beyond the spacing
tolerance, a duplicate, a gantry tilt, a slice without its position, a file cut short), a
MONOCHROME1 copy, one slice with its own rescale, a
single slice, a folder holding two series (CT5N and CT2), and compressed copies made with
libgdcm-tools' gdcmconv (JPEG lossless, JPEG-LS, JPEG 2000, RLE). From mricron-data's ch2.nii.gz:
a full MR series made with vtk-dicom-tools' niftitodicom. From python3-nibabel: the enhanced
multi-frame philips_mprage.dcm, unpacked. Usage: make_dicom_fixtures.py OUT_DIR. Exit 77 (skip)
where a package is missing.
"""

import gzip
import os
import shutil
import subprocess
import sys

try:
    import pydicom
    from pydicom.uid import generate_uid
except ImportError:
    print("DICOM fixtures skipped: python3-pydicom is not installed")
    sys.exit(77)

PYDICOM_DATA = os.path.join(os.path.dirname(pydicom.__file__), "data", "test_files", "dicomdirtests")
CT5N = os.path.join(PYDICOM_DATA, "98892001", "CT5N")
CT2 = os.path.join(PYDICOM_DATA, "77654033", "CT2")
CH2 = "/usr/share/mricron/templates/ch2.nii.gz"
MPRAGE = "/usr/lib/python3/dist-packages/nibabel/nicom/tests/data/philips_mprage.dcm.gz"


def slices(folder):
    """The series' datasets sorted by z ascending (CT5N is axial)."""
    ds = [pydicom.dcmread(os.path.join(folder, f)) for f in sorted(os.listdir(folder))]
    return sorted(ds, key=lambda d: float(d.ImagePositionPatient[2]))


def write_series(out, name, datasets, new_series=True):
    folder = os.path.join(out, name)
    os.makedirs(folder, exist_ok=True)
    uid = generate_uid()
    for i, d in enumerate(datasets):
        if new_series:
            d.SeriesInstanceUID = uid
        d.SOPInstanceUID = generate_uid()
        d.file_meta.MediaStorageSOPInstanceUID = d.SOPInstanceUID
        d.save_as(os.path.join(folder, "slice%03d.dcm" % i), write_like_original=False)
    return folder


def main():
    if len(sys.argv) != 2:
        print(__doc__)
        return 2
    out = sys.argv[1]
    if not os.path.isdir(CT5N):
        print("DICOM fixtures skipped: pydicom's test files are not installed")
        return 77
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(out)
    shutil.copytree(CT5N, os.path.join(out, "ct5n"))

    # Rule by rule. The spacing is 2.5 mm, the tolerance 1 % of it (0.025 mm).
    s = slices(CT5N)
    s[2].ImagePositionPatient[2] = float(s[2].ImagePositionPatient[2]) + 0.02
    write_series(out, "ct5n_within", s)
    s = slices(CT5N)
    s[2].ImagePositionPatient[2] = float(s[2].ImagePositionPatient[2]) + 0.05
    write_series(out, "ct5n_beyond", s)
    s = slices(CT5N)
    write_series(out, "ct5n_duplicate", s + [slices(CT5N)[3]])
    s = slices(CT5N)
    for i, d in enumerate(s):
        d.ImagePositionPatient[0] = float(d.ImagePositionPatient[0]) + 0.3 * i
    write_series(out, "ct5n_tilt", s)
    s = slices(CT5N)
    for d in s:
        d.PhotometricInterpretation = "MONOCHROME1"
    write_series(out, "ct5n_mono1", s)
    s = slices(CT5N)
    s[0].RescaleSlope = 2
    write_series(out, "ct5n_rescale", s)
    write_series(out, "ct5n_single", slices(CT5N)[1:2])
    # Unsigned pixels: CT5N's stored values are all positive, so the same bytes read as uint16.
    s = slices(CT5N)
    for d in s:
        d.PixelRepresentation = 0
    write_series(out, "ct5n_unsigned", s)
    s = slices(CT5N)
    del s[2].ImagePositionPatient
    write_series(out, "ct5n_noposition", s)
    folder = write_series(out, "ct5n_truncated", slices(CT5N))
    victim = os.path.join(folder, "slice002.dcm")
    with open(victim, "rb") as f:
        data = f.read()
    with open(victim, "wb") as f:
        f.write(data[: len(data) - 200])  # the pixel data cut short
    two = os.path.join(out, "two_series")
    shutil.copytree(CT5N, os.path.join(two, "a"))
    shutil.copytree(CT2, os.path.join(two, "b"))
    with open(os.path.join(out, "series_uids.txt"), "w") as f:
        f.write(slices(CT5N)[0].SeriesInstanceUID + "\n" + slices(CT2)[0].SeriesInstanceUID + "\n")
    # Their studies, one field a line: CT5N's StudyInstanceUID and StudyDate, then CT2's
    # StudyInstanceUID, StudyDate and StudyDescription (the catalog groups series by them).
    with open(os.path.join(out, "study_fields.txt"), "w") as f:
        a, b = slices(CT5N)[0], slices(CT2)[0]
        f.write("\n".join([a.StudyInstanceUID, a.StudyDate, b.StudyInstanceUID, b.StudyDate, b.StudyDescription]) + "\n")

    # Compressed copies (lossless), where libgdcm-tools is installed.
    if shutil.which("gdcmconv"):
        for flag, name in (("--jpeg", "jpeg"), ("--jpegls", "jpegls"), ("--j2k", "j2k"), ("--rle", "rle")):
            folder = os.path.join(out, "ct5n_" + name)
            os.makedirs(folder)
            for f in sorted(os.listdir(CT5N)):
                subprocess.run(["gdcmconv", flag, os.path.join(CT5N, f), os.path.join(folder, f)], check=True)

    # A full MR series from the NIfTI it must reproduce.
    if shutil.which("niftitodicom") and os.path.exists(CH2):
        subprocess.run(["niftitodicom", "-s", "-o", os.path.join(out, "ch2_dicom"), CH2], check=True)

    if os.path.exists(MPRAGE):
        with gzip.open(MPRAGE) as src, open(os.path.join(out, "philips_mprage.dcm"), "wb") as dst:
            shutil.copyfileobj(src, dst)
    print("DICOM fixtures in " + out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
