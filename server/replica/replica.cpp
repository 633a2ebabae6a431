#include "server/replica/replica.h"

#include <algorithm>
#include <utility>

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "server/metrics/metrics.h"
#include "server/model/model_json.h"
#include "server/storage/store.h"

namespace smiled::server {

Status ReplicaOptions::Validate() const {
  if (poll < std::chrono::milliseconds(1)) {
    return Status::InvalidArgument("must be positive", "--replica-poll");
  }
  if (max_backoff < poll) {
    return Status::InvalidArgument("the backoff limit must be at least the poll interval",
                                   "--replica-poll");
  }
  return Status::Ok();
}

Replica::Replica(ReplicaOptions options, std::unique_ptr<PrimaryClient> client,
                 ModelRegistry& models, std::shared_ptr<Metrics> metrics, WallClock clock,
                 RigCache* rigs)
    : options_(std::move(options)),
      client_(std::move(client)),
      models_(models),
      rigs_(rigs),
      clock_(std::move(clock)),
      metrics_(std::move(metrics)) {
  status_.primary = client_->base_url();
  status_.state = "waiting";
  if (metrics_) {
    snapshots_ = &metrics_->GetCounter("smiled_replica_snapshots_total",
                                       "Model snapshots fetched from the primary and published");
    failures_ = &metrics_->GetCounter("smiled_replica_sync_failures_total",
                                      "Checks of the primary that failed (down, no model, bad "
                                      "snapshot)");
    resyncs_ = &metrics_->GetCounter("smiled_replica_resyncs_total",
                                     "Times a replica dropped everything it held because its "
                                     "primary's database changed (lineage or fingerprint)");
    primary_up_ = &metrics_->GetGauge("smiled_replica_primary_up",
                                      "1 when the last check of the primary succeeded");
  }
}

Replica::~Replica() { Stop(); }

void Replica::Start() {
  thread_ = std::thread([this] { Loop(); });
}

void Replica::Stop() {
  {
    std::lock_guard lock(mu_);
    stop_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

Result<Replica::PrimaryState> Replica::Poll() const {
  auto res = client_->Get("/v1/model");
  if (!res) return Unexpected(res.error());
  if (res->status == 503) {
    return Unexpected(Status::Unavailable("the primary has no model published yet"));
  }
  if (res->status != 200) {
    return Unexpected(Status::Unavailable(fmt::format("GET /v1/model answered {}", res->status)));
  }
  const nlohmann::json doc = nlohmann::json::parse(res->body, nullptr, /*allow_exceptions=*/false);
  const auto it = doc.is_object() ? doc.find("version") : doc.end();
  if (it == doc.end() || !it->is_number_integer() || it->get<std::int64_t>() < 1) {
    return Unexpected(Status::Unavailable("GET /v1/model answered no positive \"version\""));
  }
  PrimaryState out;
  out.version = it->get<std::int64_t>();
  auto text = [](const nlohmann::json& j, const char* key) {
    const auto m = j.is_object() ? j.find(key) : j.end();
    return m != j.end() && m->is_string() ? m->get<std::string>() : std::string();
  };
  out.fingerprint = text(doc, "fingerprint");
  if (const auto r = doc.find("replication"); r != doc.end()) {
    out.lineage = text(*r, "lineage");
    out.rig_set = text(*r, "rig_set");
  }
  return out;
}

Result<std::string> Replica::FetchVersion(std::int64_t v) const {
  auto res = client_->Get(fmt::format("/v1/model/versions/{}", v));
  if (!res) return Unexpected(res.error());
  if (res->status == 404) {
    return Unexpected(Status::NotFound(fmt::format("no model version {}", v)));
  }
  if (res->status != 200) {
    return Unexpected(
        Status::Unavailable(fmt::format("GET /v1/model/versions/{} answered {}", v, res->status)));
  }
  const std::string held = lineage();
  if (!held.empty() && res->lineage != held) {
    // Another database answers now: nothing of it is pinned before the poll resyncs.
    return Unexpected(Status::Unavailable(fmt::format(
        "version {} on the primary is of lineage '{}', not '{}' (the primary's database "
        "changed: resyncing)",
        v, res->lineage, held)));
  }
  return std::move(res->body);
}

Result<storage::Rig> Replica::FetchRig(const std::string& id) const {
  auto res = client_->Get(fmt::format("/v1/rigs/{}?include=content", id));
  if (!res) return Unexpected(res.error());
  if (res->status == 404) return Unexpected(Status::NotFound(fmt::format("no rig '{}'", id)));
  if (res->status != 200) {
    return Unexpected(Status::Unavailable(fmt::format(
        "GET /v1/rigs/{}?include=content answered {}{}", id, res->status,
        res->status == 401 || res->status == 403 ? " (the replica's token must be an admin's)"
                                                 : "")));
  }
  const nlohmann::json doc = nlohmann::json::parse(res->body, nullptr, /*allow_exceptions=*/false);
  storage::Rig out;
  for (auto [key, field] :
       {std::pair{"id", &out.id}, std::pair{"name", &out.name}, std::pair{"format", &out.format},
        std::pair{"content", &out.data}, std::pair{"created_at", &out.created_at}}) {
    const auto m = doc.is_object() ? doc.find(key) : doc.end();
    if (m == doc.end() || !m->is_string()) {
      return Unexpected(Status::Unavailable(
          fmt::format("GET /v1/rigs/{}?include=content answered no string \"{}\"", id, key)));
    }
    *field = m->get<std::string>();
  }
  return out;
}

std::string Replica::ResyncReason(const PrimaryState& p) const {
  const std::string held = lineage();
  if (!held.empty() && !p.lineage.empty() && p.lineage != held) {
    return fmt::format("lineage changed ({} -> {}); resynced", held, p.lineage);
  }
  const auto current = models_.Current();
  if (current && current->version() == p.version && !p.fingerprint.empty() &&
      current->fingerprint() != p.fingerprint) {
    return fmt::format("the fingerprint of version {} changed ({} -> {}); resynced", p.version,
                       current->fingerprint(), p.fingerprint);
  }
  return {};
}

Status Replica::Fetch(std::int64_t v, const std::string& lineage, bool replace_all) {
  std::string if_none_match;
  std::string rejected_reason;
  {
    std::lock_guard lock(mu_);
    if (rejected_version_ == v) {
      if_none_match = rejected_etag_;
      rejected_reason = rejected_reason_;
    }
  }
  auto res = client_->Get(fmt::format("/v1/model/versions/{}", v), if_none_match);
  if (!res) return res.error();
  if (res->status == 304 && !if_none_match.empty()) {
    return Status::DataLoss(
        fmt::format("snapshot {} is unchanged and still rejected: {}", v, rejected_reason));
  }
  if (res->status != 200) {
    return Status::Unavailable(
        fmt::format("GET /v1/model/versions/{} answered {}", v, res->status));
  }
  if (res->lineage != lineage) {
    return Status::Unavailable(
        fmt::format("snapshot {} is of lineage '{}', the primary's model of '{}' (it changed "
                    "between two requests)",
                    v, res->lineage, lineage));
  }
  const std::size_t bytes = res->body.size();
  auto reject = [&](const Status& why) {
    std::lock_guard lock(mu_);
    rejected_version_ = v;
    rejected_etag_ = res->etag;
    rejected_reason_ = why.ToString();
    return Status::DataLoss(fmt::format("snapshot {} rejected: {}", v, why.ToString()));
  };
  auto doc = ParseModelDocument(std::move(res->body));
  if (!doc) return reject(doc.error());
  if (doc->version != v) {
    return reject(Status::DataLoss(fmt::format("the document says version {}", doc->version)));
  }
  // A stop (shutdown) cancels the build: a model of 2,000 faces takes 20-35 s.
  const auto stopping = [this] {
    std::lock_guard lock(mu_);
    return stop_;
  };
  auto model = Model::Create(std::move(*doc), nullptr, stopping);
  if (!model && stopping()) return Status::Unavailable("stopping: snapshot not rebuilt");
  if (!model) return reject(model.error());
  if (replace_all) {
    models_.ReplaceAll(*model);
    if (rigs_ != nullptr) rigs_->Clear();
  } else {
    models_.Publish(*model);
  }
  {
    std::lock_guard lock(mu_);
    status_.lineage = lineage;
  }
  if (snapshots_) snapshots_->Inc();
  spdlog::info("replica: serving model version {} from {} ({} bytes, ETag {})", v,
               client_->base_url(), bytes, res->etag.empty() ? "none" : res->etag);
  return Status::Ok();
}

void Replica::FollowRigSet(const std::string& rig_set) {
  std::string held;
  {
    std::lock_guard lock(mu_);
    held = status_.rig_set;
    status_.rig_set = rig_set;
  }
  if (rigs_ == nullptr || held == rig_set || held.empty()) return;
  const std::size_t dropped = rigs_->size();
  rigs_->Clear();
  spdlog::info("replica: the primary's rig set changed ({} -> {}): {} cached rig(s) dropped", held,
               rig_set, dropped);
}

Status Replica::SyncOnce() {
  Status result = Status::Ok();
  auto p = Poll();
  if (!p) {
    result = p.error();
  } else {
    {
      std::lock_guard lock(mu_);
      status_.primary_version = p->version;
    }
    const std::string reason = ResyncReason(*p);
    const auto current = models_.Current();
    if (!reason.empty()) {
      result = Fetch(p->version, p->lineage, /*replace_all=*/true);
      if (result.ok()) {
        spdlog::warn(
            "replica: {} is another database now: {}; every version and rig held "
            "before was dropped, serving version {}",
            client_->base_url(), reason, p->version);
        std::lock_guard lock(mu_);
        ++status_.resyncs;
        status_.last_resync_at = storage::FormatRfc3339(clock_());
        status_.last_resync_reason = reason;
        status_.rig_set = p->rig_set;
        if (resyncs_) resyncs_->Inc();
      }
    } else if (!current || current->version() != p->version) {
      result = Fetch(p->version, p->lineage, /*replace_all=*/false);
    } else if (lineage().empty()) {
      std::lock_guard lock(mu_);
      status_.lineage = p->lineage;
    }
    if (result.ok()) FollowRigSet(p->rig_set);
  }
  const auto serving = models_.Current();
  std::lock_guard lock(mu_);
  status_.serving_version = serving ? serving->version() : 0;
  if (result.ok()) {
    status_.state = "synced";
    status_.last_sync_at = storage::FormatRfc3339(clock_());
    status_.last_error.clear();
    status_.consecutive_failures = 0;
  } else {
    status_.state = serving ? "stale" : "waiting";
    status_.last_error = result.message();
    ++status_.consecutive_failures;
  }
  if (primary_up_) primary_up_->Set(result.ok() ? 1.0 : 0.0);
  if (failures_ && !result.ok()) failures_->Inc();
  return result;
}

std::chrono::milliseconds Replica::NextDelay(int failures) const {
  auto delay = options_.poll;
  for (int i = 1; i < failures && delay < options_.max_backoff; ++i) delay *= 2;
  return std::min(delay, options_.max_backoff);
}

void Replica::Loop() {
  int previous_failures = 0;
  for (;;) {
    const Status s = SyncOnce();
    const ReplicaStatus st = status();
    const auto delay = NextDelay(st.consecutive_failures);
    const double next_s = std::chrono::duration<double>(delay).count();
    if (!s.ok()) {
      const std::string serving =
          st.serving_version > 0
              ? fmt::format("still serving version {} (the last good model)", st.serving_version)
              : std::string("no model to serve yet (/readyz answers 503)");
      spdlog::warn("replica: sync with {} failed ({} in a row): {}; {}; next try in {:.1f} s",
                   st.primary, st.consecutive_failures, s.message(), serving, next_s);
    } else if (previous_failures > 0) {
      spdlog::info("replica: in sync with {} again after {} failed checks, serving version {}",
                   st.primary, previous_failures, st.serving_version);
    }
    previous_failures = st.consecutive_failures;
    std::unique_lock lock(mu_);
    if (wake_.wait_for(lock, delay, [this] { return stop_; })) return;
  }
}

ReplicaStatus Replica::status() const {
  std::lock_guard lock(mu_);
  return status_;
}

std::string Replica::lineage() const {
  std::lock_guard lock(mu_);
  return status_.lineage;
}

}  // namespace smiled::server
