# Warnings and sanitizers for every project target (STYLE.md §14).
add_library(mt_build_flags INTERFACE)
add_library(mt::build_flags ALIAS mt_build_flags)
target_compile_options(mt_build_flags INTERFACE -Wall -Wextra -Wshadow $<$<COMPILE_LANGUAGE:CXX>:-Wnon-virtual-dtor>
                       $<$<COMPILE_LANGUAGE:CXX>:-Wold-style-cast> -Wconversion -Wno-sign-conversion)
if(MT_WERROR)
  target_compile_options(mt_build_flags INTERFACE -Werror)
endif()
if(MT_SANITIZE)
  target_compile_options(mt_build_flags INTERFACE -fsanitize=${MT_SANITIZE} -fno-omit-frame-pointer
                         -fno-sanitize-recover=all)
  target_link_options(mt_build_flags INTERFACE -fsanitize=${MT_SANITIZE})
endif()
