// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// cutaway-dicom-reader: reads one DICOM series or lists the series of a folder for cutaway-server,
// which starts it (kernels/io/dicom_child.hpp): GDCM runs here, where its failures stop only this
// process.

#include "kernels/io/dicom_child.hpp"

int main(int argc, char** argv) { return cutaway::dicom_child::reader_main(argc, argv); }
