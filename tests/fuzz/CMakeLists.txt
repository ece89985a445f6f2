# SPDX-License-Identifier: Apache-2.0
# libFuzzer targets (-DCUTAWAY_FUZZ=ON with clang). tests/fuzz/run.sh makes the seed corpora from
# the packaged files the tests use and runs each target for a bounded time.
function(cutaway_fuzzer name source)
  add_executable(${name} ${source})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE ${ARGN})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endfunction()

cutaway_fuzzer(fuzz_session fuzz_session.cpp cutaway::session)
cutaway_fuzzer(fuzz_names fuzz_names.cpp cutaway::session)
cutaway_fuzzer(fuzz_scene fuzz_scene.cpp cutaway::protocol cutaway::io)
cutaway_fuzzer(fuzz_frame_header fuzz_frame_header.cpp cutaway::protocol)
cutaway_fuzzer(fuzz_multipart fuzz_multipart.cpp cutaway::pacs)
foreach(fmt nifti:.nii niftigz:.nii.gz nrrd:.nrrd metaimage:.mha dat:.dat dicom:.dcm)
  string(REPLACE ":" ";" pair ${fmt})
  list(GET pair 0 n)
  list(GET pair 1 ext)
  cutaway_fuzzer(fuzz_${n} fuzz_reader.cpp cutaway::io)
  target_compile_definitions(fuzz_${n} PRIVATE CUTAWAY_FUZZ_EXT="${ext}")
endforeach()
