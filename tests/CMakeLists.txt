# SPDX-License-Identifier: Apache-2.0
add_executable(cutaway_tests
  test_volume.cpp test_readers.cpp test_transfer_function.cpp test_camera.cpp test_raycast_analytic.cpp
  test_renderer.cpp test_protocol_json.cpp test_encode.cpp test_gpu.cpp test_parts.cpp test_scene_document.cpp test_layout.cpp test_parts_render.cpp test_messages.cpp test_session.cpp test_server.cpp test_server_config.cpp test_pick.cpp test_multipart.cpp test_isolation.cpp test_routes.cpp
  test_process_memory.cpp test_progressive.cpp test_cli.cpp)
target_link_libraries(cutaway_tests PRIVATE cutaway_tool_common cutaway::client cutaway::io cutaway::parts cutaway::render cutaway::protocol cutaway::session cutaway::scheduler cutaway::http cutaway::encode GTest::gtest GTest::gtest_main)
target_compile_definitions(cutaway_tests PRIVATE CUTAWAY_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
if(CUTAWAY_HAVE_CUDA)
  target_link_libraries(cutaway_tests PRIVATE cutaway::cuda)
  target_compile_definitions(cutaway_tests PRIVATE CUTAWAY_HAVE_CUDA=1)
endif()
include(GoogleTest)
gtest_discover_tests(cutaway_tests DISCOVERY_TIMEOUT 60)

# DICOM (GDCM) against series made from Debian's packaged files by make_dicom_fixtures.py.
set(CUTAWAY_DICOM_FIXTURES ${CMAKE_CURRENT_BINARY_DIR}/dicom-fixtures)
add_executable(cutaway_dicom_tests test_dicom.cpp)
if(CUTAWAY_DICOM_READER)  # the DICOM reader process they start
  add_dependencies(cutaway_tests cutaway-dicom-reader)
  add_dependencies(cutaway_dicom_tests cutaway-dicom-reader)
endif()
target_link_libraries(cutaway_dicom_tests PRIVATE cutaway::io cutaway::render cutaway::session GTest::gtest GTest::gtest_main)
target_compile_definitions(cutaway_dicom_tests PRIVATE CUTAWAY_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                                       CUTAWAY_DICOM_FIXTURES="${CUTAWAY_DICOM_FIXTURES}")
if(EXISTS /usr/bin/python3)
  add_test(NAME DicomFixtures COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/make_dicom_fixtures.py ${CUTAWAY_DICOM_FIXTURES})
  set_tests_properties(DicomFixtures PROPERTIES FIXTURES_SETUP dicom_fixtures TIMEOUT 120)
endif()
gtest_discover_tests(cutaway_dicom_tests DISCOVERY_TIMEOUT 60 PROPERTIES FIXTURES_REQUIRED dicom_fixtures)

# Python system tests on Debian's /usr/bin/python3: NAME, TIMEOUT seconds, SCRIPT, its arguments.
# Exit 77 is a skip (the script says why); RUN_SERIAL for those that start several servers.
function(cutaway_python_test name timeout script)
  if(EXISTS /usr/bin/python3)
    add_test(NAME ${name} COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/${script} ${ARGN})
    set_tests_properties(${name} PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT ${timeout})
  endif()
endfunction()

# The protocol's JSON Schema against PROTOCOL.md's examples (Debian's python3-jsonschema).
cutaway_python_test(ProtocolSchema 60 check_protocol_schema.py)
# cutaway-render's flags, new and old spellings, against the scene document they make (issue 24).
cutaway_python_test(RenderCli 120 check_render_cli.py $<TARGET_FILE:cutaway-render>)
# The Python client (protocol/python, python3-websockets) against the real server.
cutaway_python_test(PythonClient 300 test_python_client.py $<TARGET_FILE:cutaway-server>)
# Three servers behind Debian's HAProxy routed as deploy/k8s routes: spread, affinity, full, drain.
cutaway_python_test(ScaleOut 300 test_scale_out.py $<TARGET_FILE:cutaway-server>)
set_tests_properties(ScaleOut PROPERTIES RUN_SERIAL TRUE)
# A 2-minute soak (CPU backend): memory, descriptors, threads and latency stay flat. Once, in the
# plain build without CUDA (the GPU version runs on the device: scripts/device-deploy.sh).
if(NOT CUTAWAY_HAVE_CUDA AND NOT CUTAWAY_SANITIZE)
  cutaway_python_test(Soak 400 soak.py $<TARGET_FILE:cutaway-server> $<TARGET_FILE:cutaway-load> --seconds 120 --round 10)
  set_tests_properties(Soak PROPERTIES RUN_SERIAL TRUE)
endif()
# Faults while a victim session is served: 1000 connections, vanishing clients, a client that
# never reads, SIGTERM during a load.
cutaway_python_test(Faults 300 faults.py $<TARGET_FILE:cutaway-server>)
set_tests_properties(Faults PROPERTIES RUN_SERIAL TRUE)
# Hostile clients (issue 19): inputs that ended or starved b064a11, refused while a victim is served.
cutaway_python_test(Hostile 300 hostile.py $<TARGET_FILE:cutaway-server>)
set_tests_properties(Hostile PROPERTIES RUN_SERIAL TRUE)
# The chaos test (issue 20): a seeded random driver over the protocol beside a measured victim.
# Two minutes with seed 20 in the plain build without CUDA, 20 s under the sanitizers (the same
# code; the CUDA build's server is skipped: its CPU backend is this one).
if(NOT CUTAWAY_HAVE_CUDA AND NOT CUTAWAY_SANITIZE)
  cutaway_python_test(Chaos 400 chaos.py $<TARGET_FILE:cutaway-server> 120)
  set_tests_properties(Chaos PROPERTIES RUN_SERIAL TRUE)
elseif(CUTAWAY_SANITIZE)
  cutaway_python_test(Chaos 300 chaos.py $<TARGET_FILE:cutaway-server> 20)
  # A sanitized server is several times slower: its latency is not judged, only its behaviour.
  set_tests_properties(Chaos PROPERTIES RUN_SERIAL TRUE ENVIRONMENT CUTAWAY_CHAOS_TIMING=0)
endif()
# The bad-input table of docs/RELIABILITY.md, against the real server on corrupted files.
cutaway_python_test(BadInputs 300 bad_inputs.py $<TARGET_FILE:cutaway-server>)
# deploy/: the Kubernetes overlays rendered (kubectl kustomize) and checked against the server;
# the container's install tree staged from this build and run as the image would.
cutaway_python_test(K8sManifests 120 check_k8s.py $<TARGET_FILE:cutaway-server>)
cutaway_python_test(ContainerLayout 180 check_container.py ${CMAKE_BINARY_DIR})
# A real PACS (Debian's Orthanc with DICOMweb) on loopback, through the server and the Python client.
cutaway_python_test(PacsOrthanc 180 test_pacs.py $<TARGET_FILE:cutaway-server>)

# A bounded cutaway-load run against a local server (issue 6).
add_test(NAME LoadSmoke COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/load_smoke.sh $<TARGET_FILE:cutaway-server> $<TARGET_FILE:cutaway-load>)
set_tests_properties(LoadSmoke PROPERTIES TIMEOUT 120)
