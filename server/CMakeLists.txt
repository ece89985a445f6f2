# SPDX-License-Identifier: Apache-2.0
# server: the image encoders (PNG, JPEG), the session logic and the Beast WebSocket server.
add_library(cutaway_encode STATIC encode/png.cpp encode/jpeg.cpp)
add_library(cutaway::encode ALIAS cutaway_encode)
target_link_libraries(cutaway_encode PUBLIC cutaway::core PRIVATE ZLIB::ZLIB JPEG::JPEG)
target_compile_options(cutaway_encode PRIVATE -Wall -Wextra)

# A session apart from any socket: requests in, replies and frame jobs out.
add_library(cutaway_session STATIC session/catalog.cpp session/session.cpp session/session_requests.cpp session/session_frames.cpp)
add_library(cutaway::session ALIAS cutaway_session)
target_link_libraries(cutaway_session PUBLIC cutaway::protocol cutaway::parts cutaway::io cutaway::frame)
target_compile_options(cutaway_session PRIVATE -Wall -Wextra)

# The render side apart from any socket: sessions, render threads, JPEG threads, frame delivery
# to a sink (no Beast, so isolation is tested without sockets).
add_library(cutaway_scheduler STATIC scheduler/scheduler.cpp)
add_library(cutaway::scheduler ALIAS cutaway_scheduler)
target_link_libraries(cutaway_scheduler PUBLIC cutaway::session cutaway::render cutaway::encode spdlog::spdlog Threads::Threads)
target_compile_options(cutaway_scheduler PRIVATE -Wall -Wextra)

# A PACS over DICOMweb: the multipart parser (no network) and the HTTP client (Beast's second
# and last translation unit).
add_library(cutaway_pacs STATIC pacs/multipart.cpp pacs/dicomweb.cpp)
add_library(cutaway::pacs ALIAS cutaway_pacs)
target_link_libraries(cutaway_pacs PUBLIC cutaway::session Boost::headers Threads::Threads)
target_compile_options(cutaway_pacs PRIVATE -Wall -Wextra)

# The network side: the server and its two connection types (Boost.Beast: about 15 s each to
# compile), routing and settings (no Beast).
add_library(cutaway_http STATIC http/server.cpp http/http_connection.cpp http/ws_connection.cpp http/routes.cpp http/config.cpp
  http/process_memory.cpp)
add_library(cutaway::http ALIAS cutaway_http)
target_link_libraries(cutaway_http PUBLIC cutaway::scheduler cutaway::session cutaway::pacs cutaway::render cutaway::encode Boost::headers spdlog::spdlog Threads::Threads)
target_compile_options(cutaway_http PRIVATE -Wall -Wextra)
