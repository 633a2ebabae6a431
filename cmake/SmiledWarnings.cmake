# smiled_target_sanitize(<target>): AddressSanitizer + UndefinedBehaviorSanitizer when
# SMILED_SANITIZE is on.
function(smiled_target_sanitize target)
  if(SMILED_SANITIZE)
    target_compile_options(${target} PRIVATE -fsanitize=address,undefined -fno-omit-frame-pointer
                                              -fno-sanitize-recover=undefined)
    target_link_options(${target} PRIVATE -fsanitize=address,undefined)
  endif()
endfunction()

# smiled_target_defaults(<target>): warnings, sanitizers and -Werror for our own targets.
# Third-party headers come in as SYSTEM includes, so these flags apply to our code only.
function(smiled_target_defaults target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wconversion -Wshadow)
  # g++ 12 reports false -Wrestrict errors inside libstdc++ for `"literal" + std::string`
  # at -O2 (GCC bug 105329, fixed in 13); keep the rest of -Wall.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
    target_compile_options(${target} PRIVATE -Wno-restrict)
  endif()
  if(SMILED_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
  # Under -fsanitize=address g++ 12 reports false -Wmaybe-uninitialized inside libstdc++'s
  # <regex> (the instrumentation hides the initialisation); the release build keeps it.
  if(SMILED_SANITIZE AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    target_compile_options(${target} PRIVATE -Wno-maybe-uninitialized)
  endif()
  smiled_target_sanitize(${target})
endfunction()
