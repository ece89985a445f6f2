# SPDX-License-Identifier: Apache-2.0
# protocol: JSON <-> typed, validated scene values. Depends on kernels::core for the types and kernels::parts to turn cuts into parts.
add_library(cutaway_protocol STATIC scene_json.cpp scene_document.cpp messages.cpp)
add_library(cutaway::protocol ALIAS cutaway_protocol)
target_link_libraries(cutaway_protocol PUBLIC cutaway::core cutaway::parts nlohmann_json::nlohmann_json)
target_compile_options(cutaway_protocol PRIVATE -Wall -Wextra)

# The C++ client of the WebSocket API (protocol/client/client.hpp): cutaway-load, cutaway-latency
# and the server's socket tests. Beast only in its one source file.
add_library(cutaway_client STATIC client/client.cpp)
add_library(cutaway::client ALIAS cutaway_client)
target_link_libraries(cutaway_client PUBLIC cutaway::protocol PRIVATE Boost::headers Threads::Threads)
target_compile_options(cutaway_client PRIVATE -Wall -Wextra)
