// Issue 15: one participant on two tablets never rates a face twice. The hand-out leases of
// GET /v1/survey/next (server/survey/survey_handouts.h) on a fake clock, then over HTTP:
// 8 tablets of one participant asking at once under both policies, the lease's expiry,
// the refusal of a second rating of one (participant, face) and the replay of a response id
// (open development mode), and with tokens the ingest role survey/next needs.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <map>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "server/survey/survey_handouts.h"

#include "route_test_service.h"

using nlohmann::json;
using namespace smiled;
using server::SurveyHandouts;

namespace {

// A pick over faces f0..f9 in order: the first `count` not held elsewhere.
SurveyHandouts::Pick FirstFree(int count, std::set<std::string>* saw = nullptr) {
  return [count, saw](const SurveyHandouts::Held& held) {
    if (saw != nullptr) *saw = held.elsewhere;
    std::vector<std::string> out;
    for (int i = 0; i < 10 && static_cast<int>(out.size()) < count; ++i) {
      const std::string id = "f" + std::to_string(i);
      if (held.elsewhere.count(id) == 0) out.push_back(id);
    }
    return Result<std::vector<std::string>>(out);
  };
}

std::vector<std::string> Ids(std::initializer_list<const char*> ids) {
  return std::vector<std::string>(ids.begin(), ids.end());
}

}  // namespace

TEST_CASE("survey handouts: a face out with one tablet is not handed to another", "[handouts]") {
  auto now = std::chrono::steady_clock::time_point{};
  SurveyHandouts h([&] { return now; });
  const std::chrono::seconds lease(60);
  auto a = h.HandOut("p", "tab-a", lease, FirstFree(3));
  REQUIRE(a);
  CHECK(*a == Ids({"f0", "f1", "f2"}));
  std::set<std::string> held;
  auto b = h.HandOut("p", "tab-b", lease, FirstFree(3, &held));
  REQUIRE(b);
  CHECK(held == std::set<std::string>{"f0", "f1", "f2"});
  CHECK(*b == Ids({"f3", "f4", "f5"}));
  // The same tablet again: its own faces are not held from it (a replay answers the same).
  auto again = h.HandOut("p", "tab-a", lease, FirstFree(3, &held));
  REQUIRE(again);
  CHECK(held == std::set<std::string>{"f3", "f4", "f5"});
  CHECK(*again == *a);
  // Another participant is not affected.
  auto q = h.HandOut("q", "tab-b", lease, FirstFree(1, &held));
  REQUIRE(q);
  CHECK(held.empty());
  CHECK(*q == Ids({"f0"}));
  // Requests without a tablet share the participant's untagged holder: the same faces again
  // (a client that names no tablet keeps its answer), none of a named tablet's.
  std::set<std::string> anon_held;
  auto anon1 = h.HandOut("q", "", lease, FirstFree(2, &anon_held));
  REQUIRE(anon1);
  CHECK(anon_held == std::set<std::string>{"f0"});
  CHECK(*anon1 == Ids({"f1", "f2"}));
  auto anon2 = h.HandOut("q", "", lease, FirstFree(2, &anon_held));
  REQUIRE(anon2);
  CHECK(anon_held == std::set<std::string>{"f0"});
  CHECK(*anon2 == *anon1);
  CHECK(h.LiveLeases() == 6 + 3);
  // A rating ends its lease (and releasing what is not leased is a no-op).
  h.Release("q", "f1");
  h.Release("q", "f9");
  h.Release("nobody", "f0");
  CHECK(h.LiveLeases() == 6 + 2);
}

TEST_CASE("survey handouts: leases expire, a renewal extends them, errors lease nothing",
          "[handouts]") {
  auto now = std::chrono::steady_clock::time_point{};
  SurveyHandouts h([&] { return now; });
  const std::chrono::seconds lease(60);
  REQUIRE(h.HandOut("p", "tab-a", lease, FirstFree(2)));
  CHECK(h.SecondsToFirstExpiry("p", "tab-b").value_or(-1.0) == Approx(60.0));
  CHECK_FALSE(h.SecondsToFirstExpiry("p", "tab-a"));  // its own leases do not make it wait
  now += std::chrono::seconds(59);
  std::set<std::string> held;
  REQUIRE(h.HandOut("p", "tab-b", lease, FirstFree(1, &held)));
  CHECK(held == std::set<std::string>{"f0", "f1"});
  // tab-a asks for one face: f0 is renewed (to 59 + 60 s), and f1, not in its latest answer,
  // is free at once.
  REQUIRE(h.HandOut("p", "tab-a", lease, FirstFree(1)));
  CHECK(h.LiveLeases() == 2);
  now += std::chrono::seconds(2);
  REQUIRE(h.HandOut("p", "tab-c", lease, FirstFree(0, &held)));
  CHECK(held == std::set<std::string>{"f0", "f2"});  // f1 came back; tab-b holds f2
  CHECK(h.SecondsToFirstExpiry("p", "tab-c").value_or(-1.0) == Approx(58.0));  // f0 and f2 at 119 s
  now += std::chrono::seconds(600);
  CHECK_FALSE(h.SecondsToFirstExpiry("p", ""));
  CHECK(h.LiveLeases() == 0);
  // A failed pick leases nothing.
  auto failed = h.HandOut("p", "tab-a", lease, [](const SurveyHandouts::Held&) {
    return Result<std::vector<std::string>>(Unexpected(Status::Unavailable("disk")));
  });
  CHECK_FALSE(failed);
  CHECK(h.LiveLeases() == 0);
}

TEST_CASE("survey handouts: a holder holds its latest answer only, its own faces offered first",
          "[handouts]") {
  // Regression (issue 15 probe): when the order changed between polls, each poll leased a new
  // set and the old leases stayed, so after 12 polls one tablet held every face and the
  // participant's other tablet was refused.
  auto now = std::chrono::steady_clock::time_point{};
  SurveyHandouts h([&] { return now; });
  const std::chrono::seconds lease(600);
  std::vector<std::string> mine_seen;
  for (int poll = 0; poll < 12; ++poll) {
    // A pick that ignores what the holder held: the order rotates by 3 each poll.
    auto got = h.HandOut("p", "tab-a", lease, [&](const SurveyHandouts::Held& held) {
      mine_seen = held.mine;
      std::vector<std::string> out;
      for (int i = 0; i < 3; ++i) out.push_back("f" + std::to_string((3 * poll + i) % 40));
      return Result<std::vector<std::string>>(out);
    });
    REQUIRE(got);
    INFO("poll " << poll);
    CHECK(h.LiveLeases() == 3);
    if (poll > 0) {  // the previous answer, in its order
      const int q = poll - 1;
      CHECK(mine_seen == std::vector<std::string>{"f" + std::to_string((3 * q) % 40),
                                                  "f" + std::to_string((3 * q + 1) % 40),
                                                  "f" + std::to_string((3 * q + 2) % 40)});
    }
  }
  std::set<std::string> held;
  auto b = h.HandOut("p", "tab-b", lease, FirstFree(5, &held));
  REQUIRE(b);
  CHECK(held == std::set<std::string>{"f33", "f34", "f35"});  // tab-a's last answer only
  CHECK(b->size() == 5);
  // The order of `mine` is that of the answer, not of the face ids.
  REQUIRE(h.HandOut("p", "tab-c", lease, [](const SurveyHandouts::Held&) {
    return Result<std::vector<std::string>>(Ids({"f9", "f8", "f7"}));
  }));
  REQUIRE(h.HandOut("p", "tab-c", lease, [](const SurveyHandouts::Held& own) {
    CHECK(own.mine == Ids({"f9", "f8", "f7"}));
    return Result<std::vector<std::string>>(own.mine);
  }));
  // A failed pick keeps the holder's leases.
  CHECK_FALSE(h.HandOut("p", "tab-c", lease, [](const SurveyHandouts::Held&) {
    return Result<std::vector<std::string>>(Unexpected(Status::Unavailable("disk")));
  }));
  CHECK(h.LiveLeases() == 3 + 5 + 3);
}

TEST_CASE("survey handouts: at most 8 holders per participant; a ninth ends the oldest's leases",
          "[handouts]") {
  auto now = std::chrono::steady_clock::time_point{};
  SurveyHandouts h([&] { return now; });
  const std::chrono::seconds lease(600);
  for (int t = 0; t < 8; ++t) {
    now += std::chrono::seconds(1);
    REQUIRE(h.HandOut("p", "tab-" + std::to_string(t), lease, FirstFree(1)));
  }
  CHECK(h.LiveLeases() == 8);  // f0 .. f7, tab-0 served first
  now += std::chrono::seconds(1);
  REQUIRE(h.HandOut("p", "tab-1", lease, FirstFree(1)));  // tab-1 is now the most recent
  now += std::chrono::seconds(1);
  std::set<std::string> held;
  auto ninth = h.HandOut("p", "tab-8", lease, FirstFree(1, &held));
  REQUIRE(ninth);
  CHECK(*ninth == Ids({"f0"}));  // tab-0's face, free again
  CHECK(held.size() == 7);
  CHECK(held.count("f0") == 0);
  CHECK(h.LiveLeases() == 8);
  now += std::chrono::seconds(1);
  auto tenth = h.HandOut("p", "tab-9", lease, FirstFree(1, &held));  // ends tab-2's (f2)
  REQUIRE(tenth);
  CHECK(*tenth == Ids({"f2"}));
  CHECK(held.count("f1") == 1);  // tab-1, served again, kept its lease
  CHECK(SurveyHandouts::kMaxHolders == 8);
  // Other participants are not counted.
  REQUIRE(h.HandOut("q", "tab-0", lease, FirstFree(1, &held)));
  CHECK(held.empty());
}

namespace {

test::RouteTestService& Service() {
  static test::RouteTestService service([] {
    test::RouteTestServiceOptions o;
    o.dir_template = "smiled-handouts-XXXXXX";
    o.ingest_routes = true;
    return o;
  }());
  return service;
}

struct Reply {
  int status = 0;
  json body;
  std::string retry_after;
};

Reply Call(const std::string& method, const std::string& path, const json& body = nullptr) {
  auto c = Service().Client();
  auto r = method == "GET" ? c.Get(path) : c.Post(path, body.dump(), "application/json");
  REQUIRE(r);
  INFO(method << " " << path << " -> " << r->status << " " << r->body);
  Reply out{r->status, json::parse(r->body, nullptr, false), r->get_header_value("Retry-After")};
  REQUIRE_FALSE(out.body.is_discarded());
  return out;
}

std::vector<std::string> FaceIds(const json& next) {
  std::vector<std::string> ids;
  for (const auto& f : next["faces"]) ids.push_back(f["id"].get<std::string>());
  return ids;
}

// A UUID of the test: 8-4-4-4-12 hex digits from two numbers.
std::string Uuid(int a, int b) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%08x-0000-4000-8000-%012x", static_cast<unsigned>(a),
                static_cast<unsigned>(b));
  return buf;
}

json Rating(const std::string& id, const std::string& face, const std::string& participant,
            int quality = 5) {
  return {{"id", id},           {"face_id", face},   {"participant_id", participant},
          {"quality", quality}, {"intent", "happy"}, {"created_at", "2026-12-20T07:00:00Z"}};
}

// 8 tablets of `participant` ask for `count` faces at the same moment, then each rates what
// it got: no face is handed out twice, and every rating is stored.
void EightTablets(const std::string& participant, int count, int run) {
  auto rated = Service().store().ReadSurveyCandidates(participant);
  REQUIRE(rated);
  const std::int64_t rated_before = rated->rated;
  std::vector<std::vector<std::string>> got(8);
  std::vector<int> asked(8, 0), posted(8, 0);
  std::vector<std::thread> threads;
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&, t] {
      auto c = Service().Client();
      auto r = c.Get("/v1/survey/next?participant_id=" + participant +
                     "&count=" + std::to_string(count) + "&tablet_id=tab-" + std::to_string(t));
      if (!r) return;
      asked[t] = r->status;
      if (r->status != 200) return;
      got[t] = FaceIds(json::parse(r->body));
      json batch = {{"responses", json::array()}};
      for (std::size_t i = 0; i < got[t].size(); ++i) {
        batch["responses"].push_back(Rating(Uuid(run * 100 + t, static_cast<int>(i)), got[t][i],
                                            participant, 1 + static_cast<int>(i % 7)));
      }
      auto p = c.Post("/v1/responses", batch.dump(), "application/json");
      if (p) posted[t] = p->status;
    });
  }
  for (auto& th : threads) th.join();
  std::map<std::string, int> handed;
  for (int t = 0; t < 8; ++t) {
    INFO("tablet " << t);
    CHECK(asked[t] == 200);
    CHECK(posted[t] == 200);
    CHECK(static_cast<int>(got[t].size()) == count);
    for (const auto& id : got[t]) ++handed[id];
  }
  for (const auto& [id, n] : handed) {
    INFO("face " << id);
    CHECK(n == 1);
  }
  CHECK(handed.size() == static_cast<std::size_t>(8 * count));
  // The store agrees: the participant has exactly one rating of each face handed out.
  auto candidates = Service().store().ReadSurveyCandidates(participant);
  REQUIRE(candidates);
  CHECK(candidates->rated == rated_before + 8 * count);
}

}  // namespace

TEST_CASE("survey handouts: 8 tablets of one participant never get one face (sweep)",
          "[handouts]") {
  Service().config().survey_policy = "sweep";
  EightTablets("tabs-sweep", 3, 1);
  // A second round: the rated faces are gone for good, the rest are shared out again.
  EightTablets("tabs-sweep", 3, 2);
}

TEST_CASE("survey handouts: 8 tablets of one participant never get one face (adaptive)",
          "[handouts]") {
  auto& svc = Service();
  svc.config().survey_policy = "adaptive";
  REQUIRE(svc.models().Current());
  REQUIRE(svc.models().Current()->perception() != nullptr);
  EightTablets("tabs-adaptive", 4, 3);
  svc.config().survey_policy = "sweep";
}

TEST_CASE("survey handouts: a tablet asking again gets its faces again; others wait for expiry",
          "[handouts]") {
  auto& svc = Service();
  svc.config().survey_policy = "sweep";
  svc.config().survey_lease_s = 0.5;
  const std::string p = "/v1/survey/next?participant_id=tabs-lease&count=50";
  const Reply a = Call("GET", p + "&tablet_id=tab-a");
  REQUIRE(a.status == 200);
  CHECK(Call("GET", p + "&tablet_id=tab-a").body == a.body);  // a replay answers the same
  const Reply b = Call("GET", p + "&tablet_id=tab-b");
  REQUIRE(b.status == 200);
  auto faces = svc.store().ListFaces();
  REQUIRE(faces);
  const std::size_t total = faces->size();
  REQUIRE(total > 50);
  CHECK(FaceIds(b.body).size() == total - 50);  // only what tab-a does not hold
  for (const auto& id : FaceIds(b.body)) {
    const auto mine = FaceIds(a.body);
    CHECK(std::find(mine.begin(), mine.end(), id) == mine.end());
  }
  // Every unrated face is out: a third tablet (or a request without one) is told to wait,
  // not that the survey is complete.
  for (const std::string& who : {std::string("&tablet_id=tab-c"), std::string()}) {
    const Reply c = Call("GET", p + who);
    CHECK(c.status == 409);
    CHECK(c.body["type"] == "urn:smiled:problem:survey-handed-out");
    CHECK(c.body["errors"][0]["path"] == "query.participant_id");
    CHECK(c.retry_after == "1");
  }
  // The leases expire: the faces come back.
  std::this_thread::sleep_for(std::chrono::milliseconds(700));
  const Reply c = Call("GET", p + "&tablet_id=tab-c");
  CHECK(c.status == 200);
  CHECK(FaceIds(c.body) == FaceIds(a.body));  // the sweep's order, all free again
  svc.config().survey_lease_s = 600.0;
  // A bad tablet id is a 422 naming it.
  const Reply bad = Call("GET", p + "&tablet_id=a%20b");
  CHECK(bad.status == 422);
  CHECK(bad.body["errors"][0]["path"] == "query.tablet_id");
}

TEST_CASE("survey handouts: a second rating of one face is a 409; a replay is a duplicate",
          "[handouts]") {
  auto& svc = Service();
  svc.config().survey_policy = "sweep";
  const std::string participant = "tabs-twice";
  const Reply next = Call("GET", "/v1/survey/next?participant_id=" + participant + "&count=2");
  REQUIRE(next.status == 200);
  const auto ids = FaceIds(next.body);
  REQUIRE(ids.size() == 2);
  auto before = svc.store().GetFace(ids[0]);
  REQUIRE(before);
  const json first = {{"responses", {Rating(Uuid(900, 1), ids[0], participant, 6)}}};
  const Reply stored = Call("POST", "/v1/responses", first);
  CHECK(stored.status == 200);
  CHECK(stored.body == json({{"accepted", 1}, {"duplicates", 0}}));
  // The same id and body again (a retried upload): a duplicate, as ever.
  const Reply replay = Call("POST", "/v1/responses", first);
  CHECK(replay.status == 200);
  CHECK(replay.body == json({{"accepted", 0}, {"duplicates", 1}}));
  // Another tablet's rating of the same face under a new id: refused, naming the field.
  const json second = {{"responses",
                        {Rating(Uuid(900, 2), ids[1], participant, 3),
                         Rating(Uuid(900, 3), ids[0], participant, 2)}}};
  const Reply twice = Call("POST", "/v1/responses", second);
  CHECK(twice.status == 409);
  CHECK(twice.body["type"] == "urn:smiled:problem:already-rated");
  REQUIRE(twice.body["errors"].size() == 1);
  CHECK(twice.body["errors"][0]["path"] == "responses[1].face_id");
  CHECK(twice.body["errors"][0]["message"].get<std::string>().find(Uuid(900, 1)) !=
        std::string::npos);
  // Nothing of that batch was stored: the face counts the first rating once, the other
  // face of the batch has no rating of this participant.
  auto after = svc.store().GetFace(ids[0]);
  REQUIRE(after);
  CHECK(after->aggregate.n == before->aggregate.n + 1);
  auto candidates = svc.store().ReadSurveyCandidates(participant);
  REQUIRE(candidates);
  CHECK(candidates->rated == 1);
  // Twice in one batch: the second item is named, pointing at the first.
  const json inner = {{"responses",
                       {Rating(Uuid(900, 4), ids[1], participant, 3),
                        Rating(Uuid(900, 5), ids[1], participant, 4)}}};
  const Reply in_batch = Call("POST", "/v1/responses", inner);
  CHECK(in_batch.status == 409);
  REQUIRE(in_batch.body["errors"].size() == 1);
  CHECK(in_batch.body["errors"][0]["path"] == "responses[1].face_id");
  CHECK(in_batch.body["errors"][0]["message"].get<std::string>().find("responses[0]") !=
        std::string::npos);
  // The first alone is stored; the first rating replayed is still a duplicate.
  const json one = {{"responses", {Rating(Uuid(900, 4), ids[1], participant, 3)}}};
  CHECK(Call("POST", "/v1/responses", one).status == 200);
  CHECK(Call("POST", "/v1/responses", first).body == json({{"accepted", 0}, {"duplicates", 1}}));
  candidates = svc.store().ReadSurveyCandidates(participant);
  REQUIRE(candidates);
  CHECK(candidates->rated == 2);
}

TEST_CASE("survey handouts: a tablet keeps its faces when the order changes; remaining is sent",
          "[handouts]") {
  auto& svc = Service();
  svc.config().survey_policy = "sweep";
  const std::string participant = "tabs-order";
  const std::string p = "/v1/survey/next?participant_id=" + participant + "&count=5";
  auto faces = svc.store().ListFaces();
  REQUIRE(faces);
  const auto total = static_cast<std::int64_t>(faces->size());
  const Reply first = Call("GET", p + "&tablet_id=tab-a");
  REQUIRE(first.status == 200);
  const auto a = FaceIds(first.body);
  CHECK(first.body["remaining"] == total);  // nothing rated yet
  // Other participants rate faces between the polls, which reorders the least-rated sweep.
  for (int poll = 0; poll < 12; ++poll) {
    json batch = {{"responses", json::array()}};
    for (int i = 0; i < 4; ++i) {
      const std::string face = (*faces)[static_cast<std::size_t>((poll * 4 + i) % total)].face.id;
      batch["responses"].push_back(
          Rating(Uuid(9000 + poll, i), face, "reorder-" + std::to_string(poll)));
    }
    REQUIRE(Call("POST", "/v1/responses", batch).status == 200);
    const Reply again = Call("GET", p + "&tablet_id=tab-a");
    REQUIRE(again.status == 200);
    INFO("poll " << poll);
    CHECK(FaceIds(again.body) == a);  // its own faces first, in their order
  }
  // The other tablet gets other faces, and tab-a never held more than one answer.
  const Reply b = Call("GET", p + "&tablet_id=tab-b");
  REQUIRE(b.status == 200);
  for (const auto& id : FaceIds(b.body)) CHECK(std::find(a.begin(), a.end(), id) == a.end());
  // remaining: the participant's unrated faces (brute force over the store), handed out or not.
  json batch = {{"responses", json::array()}};
  for (int i = 0; i < 2; ++i)
    batch["responses"].push_back(Rating(Uuid(9100, i), a[i], participant));
  REQUIRE(Call("POST", "/v1/responses", batch).status == 200);
  auto candidates = svc.store().ReadSurveyCandidates(participant);
  REQUIRE(candidates);
  const Reply c = Call("GET", p + "&tablet_id=tab-a");
  REQUIRE(c.status == 200);
  CHECK(c.body["remaining"] == static_cast<std::int64_t>(candidates->unrated.size()));
  CHECK(c.body["remaining"] == total - 2);
  const auto now_a = FaceIds(c.body);
  CHECK(std::vector<std::string>(now_a.begin(), now_a.begin() + 3) ==
        std::vector<std::string>(a.begin() + 2, a.end()));  // the unrated three still first
  // The lease gauge counts what is out: tab-a's 5 and tab-b's 5 (at least; other cases' too).
  const std::string metrics = svc.metrics().Render();
  const auto at = metrics.find("\nsmiled_survey_leases ");
  REQUIRE(at != std::string::npos);
  CHECK(std::stod(metrics.substr(at + 22)) >= 10.0);
}

TEST_CASE(
    "survey handouts: under the adaptive policy a tablet keeps its faces when others rate "
    "them",
    "[handouts]") {
  auto& svc = Service();
  svc.config().survey_policy = "adaptive";
  REQUIRE(svc.models().Current());
  REQUIRE(svc.models().Current()->perception() != nullptr);
  const std::string p = "/v1/survey/next?participant_id=tabs-adaptive-own&count=6";
  const Reply first = Call("GET", p + "&tablet_id=tab-a");
  REQUIRE(first.status == 200);
  const auto a = FaceIds(first.body);
  REQUIRE(a.size() == 6);
  // Other participants rate each of tab-a's faces three times: the values a(x)/(n+1) and the
  // sweep's least-rated order both move away from them.
  for (int k = 0; k < 3; ++k) {
    json batch = {{"responses", json::array()}};
    for (std::size_t i = 0; i < a.size(); ++i) {
      batch["responses"].push_back(
          Rating(Uuid(9500 + k, static_cast<int>(i)), a[i], "adaptive-other-" + std::to_string(k)));
    }
    REQUIRE(Call("POST", "/v1/responses", batch).status == 200);
  }
  // tab-a asking again gets its own faces again: the same answer, pick kinds included.
  const Reply again = Call("GET", p + "&tablet_id=tab-a");
  REQUIRE(again.status == 200);
  CHECK(again.body == first.body);
  svc.config().survey_policy = "sweep";
}

namespace {

constexpr const char* kIngestToken = "handouts-ingest-token-0001";
constexpr const char* kClientToken = "handouts-client-token-0001";
constexpr const char* kAdminToken = "handouts-admin-token-00001";

// The same routes with tokens configured, as every non-loopback deployment runs.
test::RouteTestService& TokenService() {
  static test::RouteTestService service([] {
    test::RouteTestServiceOptions o;
    o.dir_template = "smiled-handouts-tokens-XXXXXX";
    o.ingest_routes = true;
    o.tokens =
        std::string("ingest:") + kIngestToken + ",client:" + kClientToken + ",admin:" + kAdminToken;
    return o;
  }());
  return service;
}

// GET `path` on TokenService() with `token` ("" none): the status and, for a 200, the ids.
std::pair<int, std::vector<std::string>> GetWithToken(const std::string& path,
                                                      const std::string& token) {
  auto c = TokenService().Client();
  httplib::Headers headers;
  if (!token.empty()) headers.emplace("Authorization", "Bearer " + token);
  auto r = c.Get(path, headers);
  REQUIRE(r);
  INFO("GET " << path << " -> " << r->status << " " << r->body);
  if (r->status == 401) CHECK(r->get_header_value("WWW-Authenticate").rfind("Bearer", 0) == 0);
  if (r->status != 200) return {r->status, {}};
  return {200, FaceIds(json::parse(r->body))};
}

}  // namespace

TEST_CASE(
    "survey handouts: with tokens survey/next needs the ingest role, so no other client "
    "ends a tablet's leases",
    "[handouts]") {
  // Regression (issue 15 probe): survey/next was public, and at most 8 holders per
  // participant hold leases, so any client cycling 9 tablet_ids for a participant ended a
  // real tablet's leases and was handed its faces.
  const std::string p = "/v1/survey/next?participant_id=tabs-auth&count=5&tablet_id=";
  const auto real = GetWithToken(p + "tab-real", kIngestToken);
  REQUIRE(real.first == 200);
  REQUIRE(real.second.size() == 5);
  for (int t = 0; t < 9; ++t) {
    const std::string cycled = p + "cycle-" + std::to_string(t);
    CHECK(GetWithToken(cycled, "").first == 401);
    CHECK(GetWithToken(cycled, "not-a-configured-token").first == 401);
    CHECK(GetWithToken(cycled, kClientToken).first == 403);  // the game's role is not enough
  }
  // The real tablet still holds its faces: another tablet (admin passes every ingest route)
  // is handed none of them, and the real tablet asking again gets them again.
  const auto other = GetWithToken(p + "tab-other", kAdminToken);
  REQUIRE(other.first == 200);
  CHECK(other.second.size() == 5);
  for (const auto& id : other.second) {
    CHECK(std::find(real.second.begin(), real.second.end(), id) == real.second.end());
  }
  CHECK(GetWithToken(p + "tab-real", kIngestToken) == real);
  // The rest of the survey stays as it was: the config and the faces' drawings are public.
  auto c = TokenService().Client();
  auto config = c.Get("/v1/survey/config");
  REQUIRE(config);
  CHECK(config->status == 200);
  auto svg = c.Get("/v1/faces/" + real.second[0] + ".svg");
  REQUIRE(svg);
  CHECK(svg->status == 200);
}
