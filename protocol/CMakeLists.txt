# SPDX-License-Identifier: Apache-2.0
# protocol: JSON <-> typed, validated scene values. Depends on kernels::core for the types and kernels::parts to turn cuts into parts.
add_library(cutaway_protocol STATIC scene_json.cpp messages.cpp)
add_library(cutaway::protocol ALIAS cutaway_protocol)
target_link_libraries(cutaway_protocol PUBLIC cutaway::core cutaway::parts nlohmann_json::nlohmann_json)
target_compile_options(cutaway_protocol PRIVATE -Wall -Wextra)
