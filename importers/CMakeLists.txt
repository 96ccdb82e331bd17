# Readers of other corpora's layouts into a speechmesh corpus: the Biwi 3D Audiovisual Corpus; Live Link
# Face's take CSV (blendshape weights); a video of a person speaking (FFmpeg decodes it, dlib tracks the
# face: each in one translation unit, video_decoder.cc and face_tracker.cc).
pkg_check_modules(FFMPEG REQUIRED IMPORTED_TARGET libavformat libavcodec libavutil libswscale libswresample)
find_package(dlib REQUIRED)
add_library(speechmesh_importers STATIC biwi.cc channel_take.cc livelink.cc take.cc video_take.cc video_decoder.cc face_tracker.cc)
target_link_libraries(speechmesh_importers PUBLIC speechmesh_face
                      PRIVATE speechmesh_platform PkgConfig::LIBARCHIVE PkgConfig::FFMPEG dlib::dlib)
