// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// A PACS as the catalog sees it: searches, and series fetched into local folders. The DICOMweb
// client (server/pacs) implements it; the session side needs no network code.

#include <functional>
#include <string>
#include <vector>

#include "kernels/core/error.hpp"

namespace cutaway::server {

// A DICOM UID: digits and dots, at most 64 characters (PS3.5 9.1). Names and requests are checked
// with it before a UID reaches a URL or a path.
inline bool is_dicom_uid(const std::string& u) {
  return !u.empty() && u.size() <= 64 && u.find_first_not_of("0123456789.") == std::string::npos;
}

// The PACS failed: unreachable, refused the credentials, answered what is not DICOMweb.
class PacsError : public Error {
 public:
  using Error::Error;
};

// What a viewer shows of a study or series: no patient attribute (the patient ID is a search
// key the user types, never echoed back).
struct PacsStudy {
  std::string uid, date, description, modalities;
  int series = 0;
};
struct PacsSeries {
  std::string uid, modality, description;
  int instances = 0;
};
// Empty fields match anything. date: YYYYMMDD or a range YYYYMMDD-YYYYMMDD.
struct PacsQuery {
  std::string patient_id, date, modality;
};

class PacsSource {
 public:
  virtual ~PacsSource() = default;
  // Throw PacsError with the reason (unreachable, refused credentials, a bad answer).
  virtual std::vector<PacsStudy> studies(const PacsQuery& q) = 0;
  virtual std::vector<PacsSeries> series(const std::string& study_uid) = 0;
  // The series' instances in a local folder (fetched, or found in the cache); progress hears
  // fractions of the instances fetched.
  virtual std::string fetch(const std::string& study_uid, const std::string& series_uid,
                            const std::function<void(double)>& progress) = 0;
};

}  // namespace cutaway::server
