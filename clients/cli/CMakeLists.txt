add_executable(procbake main.cpp bench_noise.cpp)
target_link_libraries(procbake PRIVATE procbake_job)
# procbake bench accuracy (issue 5): finds the bundled sample job without arguments.
target_sources(procbake PRIVATE bench_accuracy.cpp bench_accuracy_report.cpp bench_accuracy_doc.cpp)
target_compile_definitions(procbake PRIVATE PROCBAKE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
install(TARGETS procbake)
# Remote mode (submit/status/fetch/cancel) talks to procbaked through cpp-httplib.
target_sources(procbake PRIVATE remote.cpp)
target_link_libraries(procbake PRIVATE PkgConfig::HTTPLIB)
# Pipeline batches (procbake batch): local or through procbaked.
target_sources(procbake PRIVATE batch.cpp batch_manifest.cpp batch_server.cpp)
# One tile of a split bake (issue 8): what a Slurm array task runs.
target_sources(procbake PRIVATE bake_tile.cpp)
