# granq: the command-line client of granqd.
add_library(granq_client_lib STATIC cli.cc)
target_include_directories(granq_client_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(granq_client_lib PUBLIC granq_proto granq_wire granq_model granq_report granq_cli gRPC::grpc++
                      PRIVATE granq_warnings)

add_subdirectory(python)

add_executable(granq main.cc)
target_link_libraries(granq PRIVATE granq_client_lib granq_warnings)

install(TARGETS granq RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# The client carries no engine: it talks to granqd and shares only the proto, the formats, the
# formulas and the study report (granq_report, granq_analysis: pure functions of results). Checked here, at configure time, over the whole link closure.
function(granq_link_closure target out)
  set(seen "")
  set(pending ${target})
  while(pending)
    list(POP_FRONT pending t)
    if(NOT TARGET ${t} OR t IN_LIST seen)
      continue()
    endif()
    list(APPEND seen ${t})
    get_target_property(type ${t} TYPE)
    set(deps "")
    if(NOT type STREQUAL "INTERFACE_LIBRARY")
      get_target_property(deps ${t} LINK_LIBRARIES)
    endif()
    get_target_property(interface_deps ${t} INTERFACE_LINK_LIBRARIES)
    foreach(d IN LISTS deps interface_deps)
      if(d AND NOT d MATCHES "NOTFOUND$")
        string(REGEX REPLACE "^\\$<LINK_ONLY:(.*)>$" "\\1" d "${d}")
        list(APPEND pending ${d})
      endif()
    endforeach()
  endwhile()
  set(${out} ${seen} PARENT_SCOPE)
endfunction()
granq_link_closure(granq granq_closure)
foreach(forbidden granq_engine granq_spec granq_server_lib granq_store)
  if(forbidden IN_LIST granq_closure)
    message(FATAL_ERROR "granq (the client) links ${forbidden}; it must depend on the proto, "
                        "granq_wire, granq_formats, granq_model and granq_report only")
  endif()
endforeach()
