// parallel.hpp: the pool runs every piece once, from any caller, nested or not, passes
// exceptions back, and the ops that use it give the same bits at any thread count.
#include <doctest/doctest.h>

#include <text2hoi/attention.hpp>
#include <text2hoi/parallel.hpp>

#include <atomic>
#include <stdexcept>
#include <thread>
#include <vector>

TEST_CASE("parallel_for runs every index exactly once") {
  for (int threads : {1, 2, 5}) {
    t2h::ThreadPool pool(threads);
    CHECK(pool.threads() == threads);
    for (int64_t count : {0, 1, 3, 1000}) {
      std::vector<std::atomic<int>> hits(static_cast<size_t>(count));
      pool.parallel_for(count, [&](int64_t i) { ++hits[size_t(i)]; });
      for (const auto& h : hits) CHECK(h == 1);
    }
  }
}

TEST_CASE("nested calls and callers on other threads run their pieces themselves") {
  t2h::ThreadPool pool(3);
  std::atomic<int64_t> sum{0};
  pool.parallel_for(8, [&](int64_t i) {
    pool.parallel_for(4, [&](int64_t j) { sum += i * 4 + j; });  // the pool is busy: runs inline
  });
  CHECK(sum == 31 * 32 / 2);

  std::atomic<int64_t> total{0};
  std::vector<std::thread> callers;
  for (int c = 0; c < 4; ++c)
    callers.emplace_back([&] {
      for (int r = 0; r < 50; ++r) pool.parallel_for(16, [&](int64_t i) { total += i; });
    });
  for (auto& t : callers) t.join();
  CHECK(total == 4 * 50 * (15 * 16 / 2));
}

TEST_CASE("an exception in a piece reaches the caller and the pool stays usable") {
  t2h::ThreadPool pool(2);
  std::atomic<int> ran{0};
  CHECK_THROWS_AS(pool.parallel_for(10,
                                    [&](int64_t i) {
                                      ++ran;
                                      if (i == 7) throw std::runtime_error("piece 7");
                                    }),
                  std::runtime_error);
  CHECK(ran == 10);
  std::atomic<int> again{0};
  pool.parallel_for(10, [&](int64_t) { ++again; });
  CHECK(again == 10);
}

TEST_CASE("a ParallelScope routes the ops to its pool and restores the previous one") {
  t2h::ThreadPool a(2), b(3);
  CHECK(t2h::detail::current_pool() == nullptr);
  {
    t2h::ParallelScope outer(a);
    CHECK(t2h::detail::current_pool() == &a);
    {
      t2h::ParallelScope inner(b);
      CHECK(t2h::detail::current_pool() == &b);
    }
    CHECK(t2h::detail::current_pool() == &a);
  }
  CHECK(t2h::detail::current_pool() == nullptr);
}

TEST_CASE("GEMM, LayerNorm and attention give the same bits on 1, 2 and 3 threads") {
  const int64_t n = 97, d = 256, heads = 4;  // large enough to be cut into pieces
  auto values = [](size_t count, float scale) {
    std::vector<float> v(count);
    uint32_t s = 12345;
    for (float& x : v) x = scale * (float((s = s * 1664525u + 1013904223u) >> 8) / float(1 << 24) - 0.5f);
    return v;
  };
  const std::vector<float> x = values(size_t(n * d), 2.f), in_w = values(size_t(3 * d * d), 0.2f), in_b = values(size_t(3 * d), 0.1f),
                           out_w = values(size_t(d * d), 0.2f), out_b = values(size_t(d), 0.1f), gamma = values(size_t(d), 1.f),
                           beta = values(size_t(d), 1.f);
  const t2h::AttentionWeights w{t2h::TensorView{in_w.data(), {3 * d, d}}, t2h::TensorView{in_b.data(), {3 * d}},
                                t2h::TensorView{out_w.data(), {d, d}}, t2h::TensorView{out_b.data(), {d}}, int(heads)};
  std::vector<uint8_t> valid(size_t(n), 1);
  for (int64_t j = 0; j < n; j += 5) valid[size_t(j)] = 0;
  auto run = [&](int threads) {
    t2h::ThreadPool pool(threads);
    t2h::ParallelScope use(pool);
    std::vector<float> y(size_t(n * d)), z(size_t(n * d));
    t2h::AttentionMask mask;
    mask.causal = true;
    mask.key_valid = valid.data();
    t2h::self_attention(w, x.data(), n, y.data(), mask);
    t2h::layer_norm(y.data(), z.data(), n, d, gamma.data(), beta.data(), 1e-5f);
    return z;
  };
  const std::vector<float> one = run(1);
  CHECK(run(2) == one);
  CHECK(run(3) == one);
}
