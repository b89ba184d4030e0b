#pragma once
// Counts heap allocations (malloc, calloc and realloc, which operator new and Eigen's dynamic
// matrices call) while counting is on, by interposing them for the test program that links
// malloc_count.cpp (the simulator suite: real-time code must not allocate). Not under a sanitizer, which
// interposes malloc itself: there `malloc_counting_available()` is false and tests skip.
namespace vasculab::test {

bool malloc_counting_available();
/// Starts counting from zero.
void start_counting_mallocs();
/// Stops counting and returns how many allocations happened since start_counting_mallocs().
long stop_counting_mallocs();

}  // namespace vasculab::test
