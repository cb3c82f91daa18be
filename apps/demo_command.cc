// TEMPORARY placeholder so that `lucent` links; the real demo replaces this file.
#include "apps/demo_command.h"

#include <cstdio>

namespace lucent {

int RunDemo(const DemoArgs& args) {
  std::fprintf(stderr, "demo: not built yet\n");
  return 2;
}

}  // namespace lucent
