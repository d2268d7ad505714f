# granq_spec: the one bridge between the proto contract and the engine: validation of a
# granq.v1.RunSpec (field errors naming the field and the range), its conversion to the engine's
# SimulationConfig with the defaults applied, and engine results as protos. Include root is
# server/, e.g. #include "spec/validate.h".
add_library(granq_spec STATIC
  spec/convert.cc
  spec/field_error.cc
  spec/overlap.cc
  spec/proto_convert.cc
  spec/resources.cc
  spec/study.cc
  spec/validate.cc
)
target_include_directories(granq_spec PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(granq_spec
  PUBLIC granq_engine granq_proto granq_wire
  PRIVATE granq_warnings)

# granq-sim: the batch runner (docs/interfaces.md).
add_executable(granq-sim sim/granq_sim_main.cc)
target_link_libraries(granq-sim PRIVATE granq_spec granq_engine granq_report granq_cli granq_warnings)

# granq_store: the durable job store (SQLite; docs/service.md) and its RAII wrapper.
find_package(SQLite3 REQUIRED)
add_library(granq_store STATIC
  store/job_store.cc
  store/sqlite.cc
)
target_include_directories(granq_store PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(granq_store
  PUBLIC granq_proto SQLite::SQLite3
  PRIVATE granq_wire granq_warnings)

# granq_server_lib: the job manager (no gRPC) and the thin gRPC service over it.
add_library(granq_server_lib STATIC
  service/auth.cc
  service/data_dir.cc
  service/executor.cc
  service/fair_queue.cc
  service/feed_waiter.cc
  service/from_run.cc
  service/job_manager.cc
  service/local_executor.cc
  service/run_executor.cc
  service/slurm_executor.cc
  service/command.cc
  service/log.cc
  service/metrics.cc
  service/simulation_service.cc
  service/store_sink.cc
  service/store_writer.cc
  service/stream_slots.cc
  service/telemetry_follower.cc
  service/telemetry_hub.cc
)
target_include_directories(granq_server_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(granq_server_lib
  PUBLIC granq_spec granq_store granq_report granq_engine granq_proto gRPC::grpc++
  PRIVATE granq_warnings)

# granq_http: metrics, JSON and Server-Sent Events over HTTP (cpp-httplib, a compiled Debian
# library found through pkg-config: Debian ships no CMake config for it).
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
# The dashboard (GET / and /assets/...): the page's own files plus uPlot's dist files, which
# `npm ci` installs from server/http/dashboard/package-lock.json into the build directory (npm's
# cache makes a rebuild offline); embed_assets.cmake turns them into byte arrays in
# dashboard_assets.cc, so granqd needs no asset directory at run time.
find_program(NPM_PROGRAM npm REQUIRED)
set(DASHBOARD_SRC ${CMAKE_CURRENT_SOURCE_DIR}/http/dashboard)
set(DASHBOARD_NPM ${CMAKE_CURRENT_BINARY_DIR}/dashboard-npm)
set(UPLOT_DIST ${DASHBOARD_NPM}/node_modules/uplot/dist)
add_custom_command(
  OUTPUT ${UPLOT_DIST}/uPlot.iife.min.js ${UPLOT_DIST}/uPlot.min.css
  COMMAND ${CMAKE_COMMAND} -E make_directory ${DASHBOARD_NPM}
  COMMAND ${CMAKE_COMMAND} -E copy ${DASHBOARD_SRC}/package.json ${DASHBOARD_SRC}/package-lock.json
          ${DASHBOARD_NPM}
  COMMAND ${NPM_PROGRAM} ci --prefix ${DASHBOARD_NPM} --ignore-scripts --no-audit --no-fund
          --prefer-offline --loglevel=error
  # npm keeps the tarball's 1985 mtimes: touch, or Ninja would run npm ci on every build.
  COMMAND ${CMAKE_COMMAND} -E touch ${UPLOT_DIST}/uPlot.iife.min.js ${UPLOT_DIST}/uPlot.min.css
  DEPENDS ${DASHBOARD_SRC}/package.json ${DASHBOARD_SRC}/package-lock.json
  COMMENT "npm ci: the dashboard's plotting library (uPlot)"
  VERBATIM)
set(DASHBOARD_ASSETS
  /=${DASHBOARD_SRC}/index.html
  /assets/dashboard.js=${DASHBOARD_SRC}/dashboard.js
  /assets/dashboard.css=${DASHBOARD_SRC}/dashboard.css
  /assets/favicon.svg=${DASHBOARD_SRC}/favicon.svg
  /assets/uPlot.iife.min.js=${UPLOT_DIST}/uPlot.iife.min.js
  /assets/uPlot.min.css=${UPLOT_DIST}/uPlot.min.css
)
set(DASHBOARD_FILES)
foreach(entry IN LISTS DASHBOARD_ASSETS)
  string(REGEX REPLACE "^[^=]*=" "" file ${entry})
  list(APPEND DASHBOARD_FILES ${file})
endforeach()
string(REPLACE ";" "," DASHBOARD_ASSET_ARG "${DASHBOARD_ASSETS}")
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/dashboard_assets.cc
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${CMAKE_CURRENT_BINARY_DIR}/dashboard_assets.cc
          -DASSETS=${DASHBOARD_ASSET_ARG} -P ${DASHBOARD_SRC}/embed_assets.cmake
  DEPENDS ${DASHBOARD_FILES} ${DASHBOARD_SRC}/embed_assets.cmake
  COMMENT "Embedding the dashboard's files into granqd"
  VERBATIM)

add_library(granq_http STATIC
  http/http_server.cc
  ${CMAKE_CURRENT_BINARY_DIR}/dashboard_assets.cc
)
target_include_directories(granq_http PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(granq_http
  PUBLIC granq_server_lib PkgConfig::HTTPLIB
  PRIVATE granq_warnings)

# granqd: the daemon.
add_executable(granqd daemon/granqd_main.cc)
target_link_libraries(granqd PRIVATE granq_server_lib granq_http granq_cli gRPC::grpc++_reflection
                      granq_warnings)

install(TARGETS granqd granq-sim RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
