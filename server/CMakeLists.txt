# SPDX-License-Identifier: Apache-2.0
# server: the image encoders (PNG, JPEG) and the session logic of the WebSocket service (issue 4);
# the Beast server itself is not written yet.
add_library(cutaway_encode STATIC encode/png.cpp encode/jpeg.cpp)
add_library(cutaway::encode ALIAS cutaway_encode)
target_link_libraries(cutaway_encode PUBLIC cutaway::core PRIVATE ZLIB::ZLIB JPEG::JPEG)
target_compile_options(cutaway_encode PRIVATE -Wall -Wextra)

# A session apart from any socket: requests in, replies and frame jobs out.
add_library(cutaway_session STATIC session/catalog.cpp session/session.cpp)
add_library(cutaway::session ALIAS cutaway_session)
target_link_libraries(cutaway_session PUBLIC cutaway::protocol cutaway::parts cutaway::io)
target_compile_options(cutaway_session PRIVATE -Wall -Wextra)
