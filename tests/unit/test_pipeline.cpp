// End to end: the C++ pipeline on a converted file against the PyTorch reference
// pipeline on the same weights, prompt, mesh and seed (weights_tools/tests/e2e_pipeline.py
// writes model.t2h.gguf, object.obj and expected.t2h.gguf into $T2H_E2E_DIR).
//
// Tolerances: hand type, length, contact bits and the sampled points identical; every
// continuous output (object and hand vectors before and after the refiner, hand
// vertices and joints, after 1000 DDPM steps) within 1e-3 · (1 + max|ref|).
#include <doctest/doctest.h>

#include <text2hoi/pipeline.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

#include "parity.hpp"

namespace {

std::string e2e_dir() {
  const char* dir = std::getenv("T2H_E2E_DIR");
  REQUIRE_MESSAGE(dir, "T2H_E2E_DIR is not set (ctest sets it)");
  return dir;
}

struct Fixture {
  t2h::Model model;
  t2h::WeightFile expected;
  t2h::TriangleMesh mesh;
  t2h::GenerateOptions options;
};

Fixture& fixture() {
  static Fixture* f = [] {
    const std::string dir = e2e_dir();
    auto model = t2h::Model::open(dir + "/model.t2h.gguf");
    REQUIRE_MESSAGE(model, model.status().message());
    auto expected = t2h::WeightFile::open(dir + "/expected.t2h.gguf");
    REQUIRE_MESSAGE(expected, expected.status().message());
    auto mesh = t2h::load_mesh(dir + "/object.obj");
    REQUIRE_MESSAGE(mesh, mesh.status().message());
    auto* out = new Fixture{std::move(*model), std::move(*expected), std::move(*mesh), {}};
    out->options.text = *out->expected.get_string("e2e.prompt");
    out->options.seed = out->expected.find_meta("e2e.seed")->u;
    out->options.object.mesh = &out->mesh;
    return out;
  }();
  return *f;
}

t2h::TensorView expected(const std::string& name) {
  auto t = fixture().expected.tensor("e2e." + name);
  REQUIRE_MESSAGE(t, t.status().message());
  return *t;
}

void expect_close(const std::string& name, const t2h::Tensor& got, double tol) {
  t2h_test::expect_close(name, got.values(), expected(name), tol);
}

t2h::HandType hand_type(const std::string& s) {
  return s == "left" ? t2h::HandType::left : s == "both" ? t2h::HandType::both : t2h::HandType::right;
}

}  // namespace

TEST_CASE("holding and settling change the output hands and the object's path only") {
  Fixture& f = fixture();
  t2h::GenerateOptions options = f.options;
  options.frames = 12;
  options.hand = t2h::HandType::both;
  options.settle = false;
  auto raw = f.model.generate(options);
  REQUIRE_MESSAGE(raw, raw.status().message());
  options.settle = true;
  auto settled = f.model.generate(options);
  REQUIRE_MESSAGE(settled, settled.status().message());
  CHECK(raw->object_params.values() == raw->object_coarse.values());
  CHECK(raw->object_coarse.values() == settled->object_coarse.values());
  CHECK(settled->object_params.shape() == settled->object_coarse.shape());
  CHECK(raw->left.holds.empty());
  CHECK(settled->left.holds.size() == 12);
  for (const auto& [a, b] : {std::pair{&raw->left, &settled->left}, std::pair{&raw->right, &settled->right}}) {
    CHECK(a->coarse.values() == b->coarse.values());
    CHECK(a->refined.values() == b->refined.values());
    CHECK(a->params.values() == a->refined.values());
    CHECK(b->params.shape() == b->refined.shape());
  }
  CHECK(settled->timings.settle > 0);
  CHECK(raw->timings.settle == 0);
}

TEST_CASE("the whole generation matches the PyTorch reference pipeline") {
  Fixture& f = fixture();
  int64_t steps_seen = 0;
  t2h::GenerateOptions options = f.options;
  options.settle = false;  // the reference is the release's pipeline
  options.hand_from_words = false;
  options.progress = [&](int64_t done, int64_t total) {
    CHECK(done == steps_seen + 1);
    CHECK(total == f.model.pipeline().schedule().steps());
    steps_seen = done;
    return true;
  };
  auto g = f.model.generate(options);
  REQUIRE_MESSAGE(g, g.status().message());
  CHECK(steps_seen == f.model.pipeline().schedule().steps());
  std::printf("  hand type %d, %lld frames, %.0f ms (text %.0f, object %.0f, diffusion %.0f, refiner %.0f, hands %.0f)\n",
              int(g->hand_type), static_cast<long long>(g->frames), g->timings.total, g->timings.text, g->timings.object,
              g->timings.diffusion, g->timings.refiner, g->timings.hands);

  CHECK(g->hand_type == hand_type(*f.expected.get_string("e2e.hand_type")));
  CHECK(g->frames == *f.expected.get_int("e2e.frames"));
  const t2h::TensorView contact = expected("contact");
  int64_t flipped = 0;
  for (int64_t i = 0; i < contact.numel(); ++i) flipped += g->contact.data()[i] != contact.data[i];
  CHECK_MESSAGE(flipped == 0, flipped << " contact bits differ");
  expect_close("points", g->object_points, 0);
  expect_close("text_feature", g->text_feature, 1e-4);
  expect_close("contact_probability", g->contact_probability, 1e-4);
  expect_close("object", g->object_params, 1e-3);
  for (const auto& [side, hand] : {std::pair{"left", &g->left}, std::pair{"right", &g->right}}) {
    const bool present = fixture().expected.find_tensor(std::string("e2e.") + side + "_coarse") != nullptr;
    REQUIRE(hand->present == present);
    if (!present) continue;
    expect_close(std::string(side) + "_coarse", hand->coarse, 1e-3);
    expect_close(std::string(side) + "_refined", hand->refined, 1e-3);
    CHECK(hand->params.values() == hand->refined.values());  // settle off: the release's output
    expect_close(std::string(side) + "_vertices", hand->vertices, 1e-3);
    expect_close(std::string(side) + "_joints", hand->joints, 1e-3);
  }
}

namespace {

// Every output of two generations, to the bit.
void check_identical(const t2h::Generation& a, const t2h::Generation& b) {
  CHECK(a.hand_type == b.hand_type);
  CHECK(a.frames == b.frames);
  CHECK(a.object_name == b.object_name);
  CHECK(a.text_feature.values() == b.text_feature.values());
  CHECK(a.object_points.values() == b.object_points.values());
  CHECK(a.contact_probability.values() == b.contact_probability.values());
  CHECK(a.contact.values() == b.contact.values());
  CHECK(a.object_params.values() == b.object_params.values());
  for (const auto& [x, y] : {std::pair{&a.left, &b.left}, std::pair{&a.right, &b.right}}) {
    REQUIRE(x->present == y->present);
    CHECK(x->coarse.values() == y->coarse.values());
    CHECK(x->refined.values() == y->refined.values());
    CHECK(x->params.values() == y->params.values());
    CHECK(x->vertices.values() == y->vertices.values());
    CHECK(x->joints.values() == y->joints.values());
  }
}

}  // namespace

TEST_CASE("one Model used from 4 threads at once gives what it gives used in turn") {
  Fixture& f = fixture();
  std::vector<t2h::GenerateOptions> jobs(4, f.options);
  for (size_t i = 0; i < jobs.size(); ++i) {
    jobs[i].seed += i;
    jobs[i].frames = 12;  // short, so the repeats are cheap
  }
  jobs[2].refine = false;
  jobs[3].hand = t2h::HandType::both;
  std::vector<t2h::Generation> in_turn;
  for (const t2h::GenerateOptions& options : jobs) {
    auto g = f.model.generate(options);
    REQUIRE_MESSAGE(g, g.status().message());
    in_turn.push_back(std::move(*g));
  }
  std::vector<t2h::Result<t2h::Generation>> at_once(jobs.size(), t2h::Status(t2h::StatusCode::cancelled, "not run"));
  std::vector<std::thread> threads;
  for (size_t i = 0; i < jobs.size(); ++i) threads.emplace_back([&, i] { at_once[i] = f.model.generate(jobs[i]); });
  for (auto& t : threads) t.join();
  for (size_t i = 0; i < jobs.size(); ++i) {
    REQUIRE_MESSAGE(at_once[i], at_once[i].status().message());
    check_identical(in_turn[i], *at_once[i]);
  }
  CHECK(in_turn[0].object_params.values() != in_turn[1].object_params.values());  // another seed, another motion
}

TEST_CASE("1, 2 or 3 threads, an own pool or a shared one: the same bits") {
  Fixture& f = fixture();
  t2h::GenerateOptions options = f.options;
  options.frames = 12;
  options.hand = t2h::HandType::both;
  options.threads = 1;
  auto one = f.model.generate(options);
  REQUIRE_MESSAGE(one, one.status().message());
  for (int threads : {2, 3}) {
    options.threads = threads;
    auto g = f.model.generate(options);
    REQUIRE_MESSAGE(g, g.status().message());
    check_identical(*one, *g);
  }
  // One pool shared by two callers at once: one of them gets it, the other runs alone.
  t2h::ThreadPool pool(2);
  options.pool = &pool;
  std::vector<t2h::Result<t2h::Generation>> shared(2, t2h::Status(t2h::StatusCode::cancelled, "not run"));
  std::vector<std::thread> callers;
  for (size_t i = 0; i < shared.size(); ++i) callers.emplace_back([&, i] { shared[i] = f.model.generate(options); });
  for (auto& t : callers) t.join();
  for (auto& g : shared) {
    REQUIRE_MESSAGE(g, g.status().message());
    check_identical(*one, *g);
  }
  options.pool = nullptr;
  for (int bad : {-1, t2h::Pipeline::max_threads + 1}) {
    options.threads = bad;
    auto g = f.model.generate(options);
    REQUIRE(!g);
    CHECK(g.status().code() == t2h::StatusCode::invalid_argument);
    CHECK(g.status().message().find("threads") != std::string::npos);
  }
}

TEST_CASE("overrides, cancellation and bad options") {
  Fixture& f = fixture();
  t2h::GenerateOptions options = f.options;
  options.frames = 5;
  options.hand = t2h::HandType::both;
  options.refine = false;
  auto g = f.model.generate(options);
  REQUIRE_MESSAGE(g, g.status().message());
  CHECK(g->frames == 5);
  CHECK(g->left.present);
  CHECK(g->right.present);
  CHECK(g->right.refined.values() == g->right.coarse.values());
  CHECK(g->right.vertices.shape() == t2h::Shape{5, 778, 3});

  std::atomic<int> calls{0};
  options.progress = [&](int64_t, int64_t) { return ++calls < 3; };
  auto cancelled = f.model.generate(options);
  CHECK(cancelled.status().code() == t2h::StatusCode::cancelled);
  CHECK(calls == 3);

  options.progress = nullptr;
  options.frames = 151;
  CHECK(f.model.generate(options).status().message() == "frames must be 0 (automatic) or 1 … 150, got 151");
  options.frames = 0;
  options.object.mesh = nullptr;
  options.object.name = "mug";
  CHECK(f.model.generate(options).status().message() == "object 'mug' has no mesh in the weight file: pass the object's mesh");
  t2h::TriangleMesh broken = f.mesh;
  broken.vertices[7] = std::nanf("");
  options.object.mesh = &broken;
  CHECK(f.model.generate(options).status().message().find("object mesh: mesh vertex 2 has a NaN") == 0);
  options.object.mesh = &f.mesh;
  options.text = std::string("\xff\xfe", 2);
  CHECK(f.model.generate(options).status().message() == "text: text is not valid UTF-8: byte 0xFF at offset 0");
}

TEST_CASE("a file missing a stage names it") {
  t2h::WeightWriter w("test", "empty");
  const std::vector<uint8_t> bytes = w.to_bytes();
  auto model = t2h::Model::from_bytes(bytes.data(), bytes.size());
  REQUIRE_FALSE(model);
  CHECK(model.status().message().find("tokenizer.ggml") != std::string::npos);
}
