find_package(Catch2 REQUIRED)

# One Catch2 main, compiled once and shared by every test executable.
add_library(procbake_catch_main STATIC catch_main.cpp)
target_link_libraries(procbake_catch_main PUBLIC Catch2::Catch2)

set(PROCBAKE_TEST_DATA ${CMAKE_CURRENT_SOURCE_DIR})

function(procbake_test_exe name)
  file(GLOB srcs CONFIGURE_DEPENDS ${ARGN})
  add_executable(${name} ${srcs})
  target_link_libraries(${name} PRIVATE procbake_catch_main procbake_engine PkgConfig::OIIO)
  target_compile_definitions(${name} PRIVATE
    PROCBAKE_TEST_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
    PROCBAKE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    PROCBAKE_CLI="$<TARGET_FILE:procbake>")
endfunction()

procbake_test_exe(engine_tests ${CMAKE_CURRENT_SOURCE_DIR}/engine/*_test.cpp)
add_test(NAME engine COMMAND engine_tests --reporter compact)

# The job library (server/job/): job file, runner, report, accuracy.
procbake_test_exe(job_tests ${CMAKE_CURRENT_SOURCE_DIR}/job/job_spec_test.cpp
                  ${CMAKE_CURRENT_SOURCE_DIR}/job/job_spec_errors_test.cpp ${CMAKE_CURRENT_SOURCE_DIR}/job/accuracy_test.cpp)
target_link_libraries(job_tests PRIVATE procbake_job)
add_test(NAME job COMMAND job_tests --reporter compact)

# The daemon's own helpers (server/): the preview PNG writer.
procbake_test_exe(service_tests ${CMAKE_CURRENT_SOURCE_DIR}/service/*_test.cpp)
target_link_libraries(service_tests PRIVATE procbake_service)
add_test(NAME service_units COMMAND service_tests --reporter compact)

find_package(Python3 REQUIRED COMPONENTS Interpreter)
# Golden image from an independent Python + numpy implementation of SPEC's formulas
# (issue 14). numpy comes from Debian's python3-numpy (scripts/deps.sh): use the system
# interpreter when the configured one lacks it; without numpy the test fails.
execute_process(COMMAND ${Python3_EXECUTABLE} -c "import numpy" RESULT_VARIABLE PROCBAKE_NUMPY_RC OUTPUT_QUIET ERROR_QUIET)
set(PROCBAKE_PYTHON_NUMPY ${Python3_EXECUTABLE})
if(NOT PROCBAKE_NUMPY_RC EQUAL 0 AND EXISTS /usr/bin/python3)
  set(PROCBAKE_PYTHON_NUMPY /usr/bin/python3)
endif()
add_test(NAME golden_direct
         COMMAND ${PROCBAKE_PYTHON_NUMPY} ${CMAKE_CURRENT_SOURCE_DIR}/reference/golden_direct_test.py $<TARGET_FILE:procbake>)
add_test(NAME perlin_reference
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/perlin_reference_test.py $<TARGET_FILE:procbake>)
add_test(NAME cli_e2e
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/cli_test.py $<TARGET_FILE:procbake> ${PROJECT_SOURCE_DIR})
# The CLI explains itself (issue 16): --help/--version, short errors, resolved paths, hints.
add_test(NAME cli_ux
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/cli_ux_test.py $<TARGET_FILE:procbake> ${PROJECT_SOURCE_DIR})

procbake_test_exe(stability_tests ${CMAKE_CURRENT_SOURCE_DIR}/stability/*_test.cpp)
target_link_libraries(stability_tests PRIVATE procbake_job)
add_test(NAME stability COMMAND stability_tests --reporter compact)

# POV-Ray verification (SPEC §8): scenes rendered with a plain povray and diffed against
# the bakes; the hostile-job and sandbox-escape tests. Renders are small (128², windows of
# the direct bakes, the sample 512²). Without povray/bwrap the render cases FAIL;
# PROCBAKE_SKIP_POV=1 skips them deliberately (exit 77 = skipped).
procbake_test_exe(pov_tests ${CMAKE_CURRENT_SOURCE_DIR}/pov/*_test.cpp)
target_link_libraries(pov_tests PRIVATE procbake_job)
add_test(NAME pov_template COMMAND pov_tests "[template]" --reporter compact)
add_test(NAME pov_matrix COMMAND pov_tests "[matrix]" --reporter compact)
add_test(NAME pov_direct COMMAND pov_tests "[direct]" --reporter compact)
add_test(NAME pov_sample COMMAND pov_tests "[sample]" --reporter compact)
add_test(NAME pov_safety COMMAND pov_tests "[safety]" --reporter compact)
set_tests_properties(pov_matrix pov_direct pov_sample pov_safety PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77)

# Accuracy against time (issue 5): the quick bench writes CSV, Markdown and SVG with a row
# for every knob setting; checks structure and convergence, never timings.
add_test(NAME bench_accuracy
         COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/bench/accuracy_test.py $<TARGET_FILE:procbake> ${PROJECT_SOURCE_DIR})
set_tests_properties(bench_accuracy PROPERTIES TIMEOUT 300)

# Service tests (issue 3): procbaked over real loopback HTTP with a real SQLite file.
# Python 3 standard library only; each test stops by itself and is bounded in time.
foreach(t roundtrip bad_input auth idempotency crash overload slow_clients decode_budget memory kills retention
          disk_full)
  add_test(NAME service_${t}
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/service/${t}_test.py
                   $<TARGET_FILE:procbaked> $<TARGET_FILE:procbake> ${PROJECT_SOURCE_DIR})
  set_tests_properties(service_${t} PROPERTIES TIMEOUT 180 LABELS service SKIP_RETURN_CODE 77)
endforeach()
# The crash test bakes every acknowledged job once more locally to compare (~40 bakes).
set_tests_properties(service_crash PROPERTIES TIMEOUT 300)

# Clients (issue 7): batch manifests (local and through procbaked), the Blender add-on in
# Debian's Blender, the tuning page in headless Chromium, procbaked behind nginx with
# docker/nginx.conf. All on 127.0.0.1; exit 77 = skipped when blender/chromium/nginx is missing.
add_test(NAME clients_batch
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/clients/batch_test.py
                 $<TARGET_FILE:procbake> $<TARGET_FILE:procbaked>)
# Visible defaults (issue 16 item 3, docs/job.md): the detail a default material adds.
add_test(NAME clients_detail_contrast
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/clients/detail_contrast.py
                 $<TARGET_FILE:procbake> ${PROJECT_SOURCE_DIR} --check)
set_tests_properties(clients_detail_contrast PROPERTIES TIMEOUT 300 LABELS clients SKIP_RETURN_CODE 77)
foreach(t blender page nginx archive preview_region preview_cache preview_value_memo)
  add_test(NAME clients_${t}
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/clients/${t}_test.py
                   $<TARGET_FILE:procbaked> ${PROJECT_SOURCE_DIR})
  set_tests_properties(clients_${t} PROPERTIES SKIP_RETURN_CODE 77)
endforeach()
set_tests_properties(clients_batch clients_blender clients_page clients_nginx clients_archive clients_preview_region
                     clients_preview_cache clients_preview_value_memo
                     PROPERTIES TIMEOUT 300 LABELS clients)
set_tests_properties(clients_blender PROPERTIES TIMEOUT 600)

# The container image (issue 16, docker/README.md): Debian's dockerd, a debian:12 base made
# with debootstrap when missing (nothing is pulled), the image built from the checkout and
# run behind docker/nginx.conf; the sample's artifacts equal a local bake and verify passes
# inside. Fails (no skip) when dockerd cannot start. The build compiles the project: slow.
add_test(NAME container
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/clients/container_test.py
                 $<TARGET_FILE:procbake> ${PROJECT_SOURCE_DIR})
set_tests_properties(container PROPERTIES TIMEOUT 2700 LABELS container RUN_SERIAL TRUE)

# Cluster (issue 8, docs/cluster.md): tiles are exact and the streamed assembly equals
# run_job byte for byte (C++, no Slurm needed); then procbaked with --backend slurm on a
# single-node Slurm started by scripts/slurm/start-local.sh (exit 77 = skipped when Slurm
# cannot start here: not root, packages missing).
procbake_test_exe(tiles_tests ${CMAKE_CURRENT_SOURCE_DIR}/job/tiles_test.cpp)
target_link_libraries(tiles_tests PRIVATE procbake_job)
add_test(NAME cluster_tiles COMMAND tiles_tests --reporter compact)
add_test(NAME cluster_tiles_memory COMMAND tiles_tests "[.memory]" --reporter compact)
add_test(NAME stream_memory COMMAND tiles_tests "[.stream_memory]" --reporter compact)
add_test(NAME cluster_slurm
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/slurm/slurm_test.py
                 $<TARGET_FILE:procbaked> $<TARGET_FILE:procbake> ${PROJECT_SOURCE_DIR})
set_tests_properties(cluster_tiles cluster_tiles_memory stream_memory PROPERTIES TIMEOUT 300 LABELS cluster)
set_tests_properties(cluster_slurm PROPERTIES TIMEOUT 300 LABELS cluster SKIP_RETURN_CODE 77 RUN_SERIAL TRUE)

# Speed (issue 6): the peer benchmarks in quick mode (tiny sizes, one run each) check that
# every benchmark still runs and writes its tables — never their timings. Peers that are
# not installed (blender, povray, oiiotool) are reported as skipped.
add_test(NAME bench_peers_quick
         COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/bench/peers.py --quick
                 --build ${PROJECT_BINARY_DIR} --out ${CMAKE_CURRENT_BINARY_DIR}/performance_quick.md)
set_tests_properties(bench_peers_quick PROPERTIES TIMEOUT 120 LABELS bench)

# Byte identity (issue 12): every artifact of the sample and tests/e2e/hash_jobs/ has the
# sha256 recorded in tests/e2e/artifact_hashes.json (regenerate only deliberately: --update).
# Issue 13: a LUT bake stands for the direct bake of the same job; periods reported and warned.
add_test(NAME period_e2e
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/period_test.py
                 $<TARGET_FILE:procbake> ${PROJECT_SOURCE_DIR})
add_test(NAME artifact_hashes
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/artifact_hashes_test.py
                 $<TARGET_FILE:procbake> ${PROJECT_SOURCE_DIR})

# Formatting (issue 12): every tracked C++ file matches the checked-in .clang-format.
add_test(NAME format COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/format.sh --check)
# Size (issue 12): no tracked C++/Python/JS source over 700 lines, no function over 120
# (scripts/code_size.py, allow-list for data tables only); code_size_checker tests the checker.
add_test(NAME code_size COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/code_size.py
                                --root ${PROJECT_SOURCE_DIR})
add_test(NAME code_size_checker
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/scripts/code_size_test.py ${PROJECT_SOURCE_DIR})
set_tests_properties(format code_size code_size_checker PROPERTIES LABELS style TIMEOUT 120)
