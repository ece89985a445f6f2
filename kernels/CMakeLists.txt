# SPDX-License-Identifier: Apache-2.0
# kernels: the domain and the compute, no networking. core/io/frame/render build without CUDA;
# cuda only with a toolkit.

add_library(cutaway_core STATIC
  core/camera.cpp core/image.cpp core/quality.cpp core/scene.cpp core/text.cpp core/thread_pool.cpp
  core/transfer_function.cpp core/volume.cpp)
add_library(cutaway::core ALIAS cutaway_core)
target_include_directories(cutaway_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(cutaway_core PUBLIC Threads::Threads)
target_compile_options(cutaway_core PRIVATE -Wall -Wextra)

add_library(cutaway_io STATIC
  io/io_util.cpp io/nifti.cpp io/nrrd.cpp io/metaimage.cpp io/dat.cpp io/phantom.cpp io/label_table.cpp)
add_library(cutaway::io ALIAS cutaway_io)
target_link_libraries(cutaway_io PUBLIC cutaway::core PRIVATE ZLIB::ZLIB)
# DICOM through GDCM, optional (the GPU machine's image has none): without it, DICOM is off and
# says so. Debian's GDCM config also needs libgdcm-tools (its targets name the tools).
if(CUTAWAY_WITH_GDCM)
  find_package(GDCM CONFIG QUIET)
endif()
if(GDCM_FOUND AND TARGET gdcmMSFF)
  target_sources(cutaway_io PRIVATE io/dicom.cpp io/dicom_bytes.cpp io/dicom_series.cpp io/dicom_isolated.cpp io/dicom_reader_child.cpp)
  target_link_libraries(cutaway_io PRIVATE gdcmMSFF)
  target_compile_definitions(cutaway_io PUBLIC CUTAWAY_HAVE_GDCM=1)
  # GDCM runs in a child process, tools/cutaway-dicom-reader (kernels/io/dicom_child.hpp): found
  # beside the running program, or here, in the build tree (the tests).
  set(CUTAWAY_DICOM_READER ON CACHE INTERNAL "")
  target_compile_definitions(cutaway_io PRIVATE "CUTAWAY_DICOM_READER_BUILT=\"$<TARGET_FILE:cutaway-dicom-reader>\"")
  message(STATUS "Cutaway: DICOM ON (GDCM ${GDCM_VERSION})")
else()
  set(CUTAWAY_DICOM_READER OFF CACHE INTERNAL "")
  target_sources(cutaway_io PRIVATE io/dicom_off.cpp)
  message(STATUS "Cutaway: DICOM OFF (GDCM not found: install libgdcm-dev and libgdcm-tools)")
endif()
target_compile_options(cutaway_io PRIVATE -Wall -Wextra)

add_library(cutaway_frame STATIC render/frame_setup.cpp render/frame_tables.cpp render/pick.cpp render/progressive.cpp)
add_library(cutaway::frame ALIAS cutaway_frame)
target_link_libraries(cutaway_frame PUBLIC cutaway::core cutaway::parts)
target_compile_options(cutaway_frame PRIVATE -Wall -Wextra)

add_library(cutaway_render STATIC render/cpu_renderer.cpp)
add_library(cutaway::render ALIAS cutaway_render)
target_link_libraries(cutaway_render PUBLIC cutaway::frame)
target_compile_options(cutaway_render PRIVATE -Wall -Wextra)

if(CUTAWAY_HAVE_CUDA)
  # The kernels, one translation unit per launch instance (raycast_instances.cuh lists them), so
  # that a many-core build compiles them in parallel.
  file(STRINGS cuda/raycast_instances.cuh cutaway_instance_line REGEX "^#define CUTAWAY_RAYCAST_INSTANCES [0-9]+$")
  string(REGEX REPLACE ".* " "" cutaway_instances "${cutaway_instance_line}")
  set(cutaway_instance_sources)
  math(EXPR cutaway_last_instance "${cutaway_instances} - 1")
  foreach(i RANGE ${cutaway_last_instance})
    set(f ${CMAKE_CURRENT_BINARY_DIR}/cuda/raycast_instance_${i}.cu)
    file(CONFIGURE OUTPUT ${f} CONTENT "// Made by kernels/CMakeLists.txt.\n#define CUTAWAY_RAYCAST_INSTANCE ${i}\n#include \"kernels/cuda/raycast_instances.cuh\"\n")
    list(APPEND cutaway_instance_sources ${f})
  endforeach()
  add_library(cutaway_cuda STATIC cuda/cuda_renderer.cu cuda/device_volume.cu cuda/texture_rate.cu ${cutaway_instance_sources})
  add_library(cutaway::cuda ALIAS cutaway_cuda)
  target_link_libraries(cutaway_cuda PUBLIC cutaway::frame CUDA::cudart_static)
  target_compile_options(cutaway_cuda PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:--expt-relaxed-constexpr -lineinfo>)
  # nvJPEG (part of the toolkit where installed) encodes frames on the device; optional.
  find_file(CUTAWAY_NVJPEG_H nvjpeg.h PATHS ${CUDAToolkit_INCLUDE_DIRS} NO_DEFAULT_PATH)
  if(TARGET CUDA::nvjpeg AND CUTAWAY_NVJPEG_H)
    target_link_libraries(cutaway_cuda PRIVATE CUDA::nvjpeg)
    target_compile_definitions(cutaway_cuda PRIVATE CUTAWAY_HAVE_NVJPEG=1)
    message(STATUS "Cutaway: nvJPEG ON (${CUTAWAY_NVJPEG_H})")
  else()
    message(STATUS "Cutaway: nvJPEG OFF (not in this CUDA toolkit): frames are encoded on the CPU")
  endif()
  target_link_libraries(cutaway_render PUBLIC cutaway::cuda)
  target_compile_definitions(cutaway_render PUBLIC CUTAWAY_HAVE_CUDA=1)
endif()

add_library(cutaway_parts STATIC parts/polyhedron.cpp parts/cuts.cpp parts/part_tree.cpp parts/layout.cpp parts/labels.cpp parts/exploded.cpp
  parts/scene_document.cpp)
add_library(cutaway::parts ALIAS cutaway_parts)
target_link_libraries(cutaway_parts PUBLIC cutaway::core)
target_compile_options(cutaway_parts PRIVATE -Wall -Wextra)
