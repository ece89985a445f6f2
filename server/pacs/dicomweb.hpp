// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// A DICOMweb client (QIDO-RS searches, WADO-RS instances) over Boost.Beast's HTTP: the PACS the
// catalog opens "pacs:STUDY/SERIES" names from. The only Beast translation unit besides the
// server's.

#include <cstdint>
#include <memory>
#include <string>

#include "server/session/pacs_source.hpp"

namespace cutaway::server::pacs {

struct DicomWebConfig {
  // http://HOST[:PORT]/PREFIX, the DICOMweb root (Orthanc: http://127.0.0.1:8042/dicom-web).
  // Plain HTTP: TLS to a PACS is for a proxy on loopback or the private network to terminate.
  std::string url;
  // Basic (user and password) or bearer (token) authentication, from a config file or the
  // environment (CUTAWAY_PACS_USER, CUTAWAY_PACS_PASSWORD, CUTAWAY_PACS_TOKEN), never flags.
  std::string user, password, token;
  std::string cache_dir;                                // fetched series, one folder each
  std::uint64_t cache_bytes = std::uint64_t(4) << 30;   // the cache's bound (oldest go first)
  double timeout_s = 60;                                // per HTTP exchange
};

// Throws InvalidArgument for a URL that is not http://..., or an unusable cache folder.
std::shared_ptr<PacsSource> make_dicomweb(const DicomWebConfig& cfg);

}  // namespace cutaway::server::pacs
