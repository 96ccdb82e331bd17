# `speechmesh proxy` (proxy.h): one endpoint in front of several daemons. It reuses the daemon's
# configuration, control router and logger, and the clients' CURVE setup.
add_library(speechmesh_proxy STATIC proxy.cc)
target_link_libraries(speechmesh_proxy PUBLIC speechmesh_daemon speechmesh_clients)
