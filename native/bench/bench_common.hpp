// What the native benchmarks share: the command line (--help, positive integer arguments), failing
// loudly, and the closing wall-time line.
#pragma once
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "pinvik/types.hpp"

namespace bench {

using Clock = std::chrono::steady_clock;

// Prints `usage` (after the program name) and returns true when the first argument asks for help.
inline bool help_asked(int argc, char** argv, const char* usage) {
  if (argc < 2 || (std::string(argv[1]) != "-h" && std::string(argv[1]) != "--help")) return false;
  std::printf("usage: %s %s\n", argv[0], usage);
  return true;
}

[[noreturn]] inline void die(const char* program, const std::string& msg) {
  std::fprintf(stderr, "%s: ERROR: %s\n", program, msg.c_str());
  std::exit(1);
}

// Positional argument i (1-based) as an integer > 0, `fallback` when absent.
inline int positive_arg(int argc, char** argv, int i, int fallback, const char* program, const char* name) {
  const int v = argc > i ? std::atoi(argv[i]) : fallback;
  if (v <= 0) die(program, std::string(name) + " must be > 0");
  return v;
}

inline void print_total(Clock::time_point start) {
  std::printf("\ntotal benchmark time %.1f s\n", std::chrono::duration<double>(Clock::now() - start).count());
}

}  // namespace bench
