# SPDX-License-Identifier: Apache-2.0
add_executable(cutaway_tests
  test_volume.cpp test_readers.cpp test_transfer_function.cpp test_camera.cpp test_raycast_analytic.cpp
  test_renderer.cpp test_protocol_json.cpp test_encode.cpp test_gpu.cpp test_parts.cpp test_layout.cpp test_parts_render.cpp test_messages.cpp test_session.cpp test_server.cpp test_server_config.cpp test_pick.cpp)
target_link_libraries(cutaway_tests PRIVATE cutaway::io cutaway::parts cutaway::render cutaway::protocol cutaway::session cutaway::http cutaway::encode GTest::gtest GTest::gtest_main)
target_compile_definitions(cutaway_tests PRIVATE CUTAWAY_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
if(CUTAWAY_HAVE_CUDA)
  target_link_libraries(cutaway_tests PRIVATE cutaway::cuda)
  target_compile_definitions(cutaway_tests PRIVATE CUTAWAY_HAVE_CUDA=1)
endif()
include(GoogleTest)
gtest_discover_tests(cutaway_tests DISCOVERY_TIMEOUT 60)
