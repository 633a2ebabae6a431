# smiled_target_defaults(<target>): warnings, sanitizers and -Werror for our own targets.
# Third-party headers come in as SYSTEM includes, so these flags apply to our code only.
function(smiled_target_defaults target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wconversion -Wshadow)
  if(SMILED_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
  if(SMILED_SANITIZE)
    target_compile_options(${target} PRIVATE -fsanitize=address,undefined -fno-omit-frame-pointer
                                              -fno-sanitize-recover=undefined)
    target_link_options(${target} PRIVATE -fsanitize=address,undefined)
  endif()
endfunction()
