# SPDX-License-Identifier: Apache-2.0
# server: today the image encoders (PNG, JPEG); the WebSocket service joins them in issue 4.
add_library(cutaway_encode STATIC encode/png.cpp encode/jpeg.cpp)
add_library(cutaway::encode ALIAS cutaway_encode)
target_link_libraries(cutaway_encode PUBLIC cutaway::core PRIVATE ZLIB::ZLIB JPEG::JPEG)
target_compile_options(cutaway_encode PRIVATE -Wall -Wextra)
