# mt::align: forced phone alignment with pocketsphinx (lab side: linked into the `meshtalk`
# tool for eval-real, never into meshtalkd). Contract: include/mt/align/align.h.
# Debian 12: libpocketsphinx-dev, libsphinxbase-dev (headers and libraries), pocketsphinx-en-us
# (the acoustic model and dictionary it loads at run time).
# pocketsphinx.pc names an include folder that Debian does not ship (/usr/include/sphinxbase,
# the headers are under the multiarch folder), which an imported pkg-config target refuses:
# find the headers and libraries directly.
find_path(MT_POCKETSPHINX_INCLUDE pocketsphinx.h PATH_SUFFIXES pocketsphinx REQUIRED)
find_path(MT_SPHINXBASE_INCLUDE sphinxbase/fsg_model.h
          PATHS /usr/include/${CMAKE_LIBRARY_ARCHITECTURE} REQUIRED)
find_library(MT_POCKETSPHINX_LIB pocketsphinx REQUIRED)
find_library(MT_SPHINXBASE_LIB sphinxbase REQUIRED)

add_library(mt_align STATIC src/align.cpp)
add_library(mt::align ALIAS mt_align)
target_include_directories(mt_align PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# pocketsphinx.h includes its siblings and sphinxbase's by their short names. System: their
# headers are not warning-clean under -Wall -Wextra -Werror.
target_include_directories(mt_align SYSTEM PRIVATE ${MT_POCKETSPHINX_INCLUDE} ${MT_SPHINXBASE_INCLUDE}
                           ${MT_SPHINXBASE_INCLUDE}/sphinxbase)
target_link_libraries(mt_align PUBLIC mt::core PRIVATE ${MT_POCKETSPHINX_LIB} ${MT_SPHINXBASE_LIB}
                      mt::build_flags)
