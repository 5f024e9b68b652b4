// SharedWorkspace (nmpc/shared_workspace.hpp): two workspaces in one block,
// switched by construction in place.
#include "nmpc/shared_workspace.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>

namespace {

struct Big {
  std::array<double, 64> v{};
};
struct Small {
  explicit Small(int n = 3) : n(n) {}
  int n;
  std::array<float, 4> w{{1.0f, 2.0f, 3.0f, 4.0f}};
};
struct Names {
  static constexpr const char* kFirst = "big";
  static constexpr const char* kSecond = "small";
};
using Shared = nmpc::SharedWorkspace<Big, Small, Names>;

TEST(SharedWorkspace, IsTheLargerOnesSizeNotTheSum) {
  EXPECT_LE(sizeof(Shared), std::max(sizeof(Big), sizeof(Small)) + alignof(Shared));
  EXPECT_LT(sizeof(Shared), sizeof(Big) + sizeof(Small));
}

TEST(SharedWorkspace, SwitchesByConstructionAndKeepsWhatIsInUse) {
  static Shared ws;
  ASSERT_TRUE(ws.first_in_use());
  EXPECT_EQ(ws.first().v[10], 0.0);  // default-constructed
  ws.first().v[10] = 7.5;
  EXPECT_EQ(ws.use_first().v[10], 7.5) << "use_first() while in use must not reconstruct";

  Small& s = ws.use_second(9);  // constructed from the arguments
  EXPECT_FALSE(ws.first_in_use());
  EXPECT_EQ(s.n, 9);
  EXPECT_EQ(s.w[3], 4.0f);
  s.n = 11;
  EXPECT_EQ(ws.use_second(5).n, 11) << "use_second() while in use must not reconstruct";

  Big& b = ws.use_first();  // a fresh Big: the Small's bytes are gone
  EXPECT_TRUE(ws.first_in_use());
  EXPECT_TRUE(std::all_of(b.v.begin(), b.v.end(), [](double x) { return x == 0.0; }));
}

}  // namespace
