# SPDX-License-Identifier: Apache-2.0
add_library(cutaway_tool_common STATIC cli.cpp)
target_link_libraries(cutaway_tool_common PUBLIC cutaway::core)

add_executable(cutaway-render render_main.cpp)
target_link_libraries(cutaway-render PRIVATE cutaway_tool_common cutaway::io cutaway::render cutaway::protocol cutaway::encode)

add_executable(cutaway-bench bench_main.cpp bench_plot.cpp bench_parts.cpp)
target_link_libraries(cutaway-bench PRIVATE cutaway_tool_common cutaway::io cutaway::parts cutaway::render cutaway::protocol cutaway::encode nlohmann_json::nlohmann_json)
if(CUTAWAY_HAVE_CUDA)
  target_link_libraries(cutaway-bench PRIVATE cutaway::cuda)
  target_compile_definitions(cutaway-bench PRIVATE CUTAWAY_HAVE_CUDA=1)
endif()

add_executable(cutaway-server server_main.cpp)
target_link_libraries(cutaway-server PRIVATE cutaway_tool_common cutaway::http)

add_executable(cutaway-latency latency_main.cpp)
target_link_libraries(cutaway-latency PRIVATE cutaway_tool_common cutaway::client)

add_executable(cutaway-load load_main.cpp)
target_link_libraries(cutaway-load PRIVATE cutaway_tool_common cutaway::client Threads::Threads)

# GDCM's process (kernels/io/dicom_child.hpp): every program that reads volumes starts it.
if(CUTAWAY_DICOM_READER)
  add_executable(cutaway-dicom-reader dicom_reader_main.cpp)
  target_link_libraries(cutaway-dicom-reader PRIVATE cutaway::io)
  add_dependencies(cutaway-server cutaway-dicom-reader)
  add_dependencies(cutaway-render cutaway-dicom-reader)
  add_dependencies(cutaway-bench cutaway-dicom-reader)
  set(cutaway_dicom_reader cutaway-dicom-reader)
endif()

# `cmake --install` lays out what the container image holds (deploy/container/stage.sh adds the
# web client, the demo data and the shared libraries): bin/, lib/ (found through the RUNPATH
# $ORIGIN/../lib), share/cutaway/.
set_target_properties(cutaway-server cutaway-render cutaway-load cutaway-latency ${cutaway_dicom_reader} PROPERTIES INSTALL_RPATH "$ORIGIN/../lib"
                      BUILD_WITH_INSTALL_RPATH ON)
# DT_RPATH, not DT_RUNPATH: the loader searches it for the libraries' own dependencies too (GDCM's
# codecs, libopenjp2, ...), which the image has only in lib/.
foreach(t cutaway-server cutaway-render cutaway-load cutaway-latency ${cutaway_dicom_reader})
  target_link_options(${t} PRIVATE "LINKER:--disable-new-dtags")
endforeach()
install(TARGETS cutaway-server cutaway-render cutaway-load cutaway-latency ${cutaway_dicom_reader} RUNTIME DESTINATION bin)
install(FILES ${PROJECT_SOURCE_DIR}/protocol/examples/demo_scene.json ${PROJECT_SOURCE_DIR}/deploy/container/cutaway.json
        DESTINATION share/cutaway)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/web-client/public/ DESTINATION share/cutaway/web OPTIONAL
        PATTERN "*.map" EXCLUDE)
