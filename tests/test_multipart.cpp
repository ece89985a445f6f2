// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// multipart/related bodies as WADO-RS sends them (the shape Orthanc's answers have), and the
// malformed ones a PACS or a man in the middle could send.

#include <gtest/gtest.h>

#include "kernels/core/error.hpp"
#include "server/pacs/multipart.hpp"

namespace cutaway::server::pacs {
namespace {

TEST(Multipart, BoundaryFromTheContentType) {
  EXPECT_EQ(multipart_boundary("multipart/related; type=\"application/dicom\"; boundary=abc-123"), "abc-123");
  EXPECT_EQ(multipart_boundary("Multipart/Related; boundary=\"q u;o\"; type=x"), "q u;o");
  EXPECT_THROW(multipart_boundary("application/dicom"), Error);
  EXPECT_THROW(multipart_boundary("multipart/related; type=x"), Error);
  EXPECT_THROW(multipart_boundary("multipart/related; boundary=\"open"), Error);
}

TEST(Multipart, PartsWithAndWithoutContentLength) {
  // Bodies with CR LF and the boundary's own text inside: only a delimiter line ends a part.
  const std::string a = std::string("DICM\r\n--bX\0\1", 12), b = "second";
  const std::string body = "preamble\r\n--B\r\nContent-Type: application/dicom\r\nContent-Length: 12\r\n\r\n" + a +
                           "\r\n--B\r\ncontent-type: application/dicom\r\n\r\n" + b + "\r\n--B--\r\n";
  const std::vector<Part> parts = parse_multipart(body, "B");
  ASSERT_EQ(parts.size(), 2u);
  EXPECT_EQ(parts[0].body, a);
  EXPECT_EQ(parts[0].headers.at("content-type"), "application/dicom");
  EXPECT_EQ(parts[1].body, b);
  EXPECT_TRUE(parse_multipart("--B--", "B").empty());
}

TEST(Multipart, MalformedBodiesAreErrorsNotCrashes) {
  EXPECT_THROW(parse_multipart("no boundary here", "B"), Error);
  EXPECT_THROW(parse_multipart("--B\r\nContent-Type: x\r\n", "B"), Error);        // no blank line
  EXPECT_THROW(parse_multipart("--B\r\nContent-Type: x\r\n\r\nbody", "B"), Error);  // no closing delimiter
  EXPECT_THROW(parse_multipart("--B\r\nbroken header\r\n\r\nx\r\n--B--", "B"), Error);
  EXPECT_THROW(parse_multipart("--B\r\nContent-Length: 99\r\n\r\nshort\r\n--B--", "B"), Error);
  EXPECT_THROW(parse_multipart("--B\r\nContent-Length: 2\r\n\r\nshort\r\n--B--", "B"), Error);
  EXPECT_THROW(parse_multipart("--B\r\nContent-Length: -1\r\n\r\nx\r\n--B--", "B"), Error);
  EXPECT_THROW(parse_multipart("--B", "B"), Error);
}

}  // namespace
}  // namespace cutaway::server::pacs
