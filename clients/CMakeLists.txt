# The daemon's clients (clients.h: subscribe, replay, control requests) and, in a library of its own, the
# browser gateway (web_gateway.h), the one user of Boost.Beast, in one translation unit (web_gateway.cc;
# web_routes.cc has none): what links only the clients does not compile Beast (the daemon and the threaded
# tests under ThreadSanitizer).
add_library(speechmesh_clients STATIC clients.cc)
target_include_directories(speechmesh_clients PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(speechmesh_clients PUBLIC speechmesh_protocol cppzmq PkgConfig::ZMQ
                      PRIVATE speechmesh_speech speechmesh_platform pthread)

# The VMC bridge (vmc.h): frames as avatar blendshape weights over OSC (liblo).
add_library(speechmesh_vmc STATIC vmc.cc)
target_link_libraries(speechmesh_vmc PUBLIC speechmesh_clients speechmesh_face PRIVATE PkgConfig::LIBLO)

add_library(speechmesh_web STATIC web_gateway.cc web_routes.cc)
target_link_libraries(speechmesh_web PUBLIC speechmesh_clients
                      PRIVATE speechmesh_beast nlohmann_json::nlohmann_json pthread)
# Where `speechmesh web` finds the viewer page and the npm packages scripts/install-deps.sh installs there.
target_compile_definitions(speechmesh_web PRIVATE SPEECHMESH_VIEWER_DIR="${PROJECT_SOURCE_DIR}/clients/viewer")
