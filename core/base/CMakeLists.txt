# Errors, time, matrices, huge-page memory, random numbers, text, SHA-256, atomic files, the configuration schema, msgpack.
add_library(speechmesh_base STATIC atomic_file.cc huge_pages.cc sha256.cc text.cc)
target_include_directories(speechmesh_base PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(speechmesh_base PUBLIC Eigen3::Eigen tomlplusplus::tomlplusplus PRIVATE OpenSSL::Crypto)
# msgpack-cxx is header-only; without Boost.
target_compile_definitions(speechmesh_base PUBLIC MSGPACK_NO_BOOST MSGPACK_DEFAULT_API_VERSION=3)
