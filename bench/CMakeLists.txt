# Google Benchmark programs; `make bench` builds and runs them. Not part of `make test`.
add_executable(vasculab_bench bench_main.cpp phantom_bench.cpp image_io_bench.cpp)
target_link_libraries(vasculab_bench PRIVATE vasculab::modeller benchmark::benchmark)
vasculab_warnings(vasculab_bench)
