// The survey's hand-out leases (survey_handouts.h, issue 15).
#include "server/survey/survey_handouts.h"

#include <algorithm>
#include <map>
#include <utility>

namespace smiled::server {
namespace {

// Forget idle participants after this many hand-outs (a bound on memory, not on behaviour:
// an idle participant holds nothing).
constexpr std::uint64_t kSweepEvery = 1024;

}  // namespace

SurveyHandouts::SurveyHandouts(Clock clock) : clock_(std::move(clock)) {}

std::chrono::steady_clock::time_point SurveyHandouts::Now() const {
  return clock_ ? clock_() : std::chrono::steady_clock::now();
}

std::shared_ptr<SurveyHandouts::Participant> SurveyHandouts::Find(const std::string& participant) {
  std::lock_guard<std::mutex> lock(mu_);
  auto& p = participants_[participant];
  if (!p) p = std::make_shared<Participant>();
  return p;
}

void SurveyHandouts::Release(const std::string& participant, const std::string& face) {
  std::shared_ptr<Participant> p;
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = participants_.find(participant);
    if (it == participants_.end()) return;
    p = it->second;
  }
  std::lock_guard<std::mutex> lock(p->mu);
  p->faces.erase(face);
}

void SurveyHandouts::Expire(Participant& p, std::chrono::steady_clock::time_point now) const {
  for (auto it = p.faces.begin(); it != p.faces.end();) {
    it = it->second.expires <= now ? p.faces.erase(it) : std::next(it);
  }
}

void SurveyHandouts::CapHolders(Participant& p, const std::string& who) {
  // Each other holder's last hand-out: the latest expiry of its leases (every lease of one
  // answer expires at once, and a newer answer expires later).
  std::map<std::string, std::chrono::steady_clock::time_point> last;
  for (const auto& [face, l] : p.faces) {
    if (l.holder == who) continue;
    auto [it, fresh] = last.emplace(l.holder, l.expires);
    if (!fresh) it->second = std::max(it->second, l.expires);
  }
  while (last.size() >= kMaxHolders) {
    const auto oldest =
        std::min_element(last.begin(), last.end(), [](const auto& a, const auto& b) {
          return a.second < b.second;  // ties: the smaller name (the map's order)
        });
    std::erase_if(p.faces, [&](const auto& f) { return f.second.holder == oldest->first; });
    last.erase(oldest);
  }
}

void SurveyHandouts::Sweep() {
  std::lock_guard<std::mutex> lock(mu_);
  if (++calls_ % kSweepEvery != 0) return;
  const auto now = Now();
  for (auto it = participants_.begin(); it != participants_.end();) {
    Participant& p = *it->second;
    std::unique_lock<std::mutex> busy(p.mu, std::try_to_lock);
    if (busy.owns_lock()) Expire(p, now);
    // Only the map holds an idle entry (use_count 1): no hand-out can be using it.
    const bool idle = busy.owns_lock() && p.faces.empty() && it->second.use_count() == 1;
    if (busy.owns_lock()) busy.unlock();
    it = idle ? participants_.erase(it) : std::next(it);
  }
}

Result<std::vector<std::string>> SurveyHandouts::HandOut(const std::string& participant,
                                                         const std::string& holder,
                                                         std::chrono::duration<double> lease,
                                                         const Pick& pick) {
  const std::string who = HolderName(holder);
  Result<std::vector<std::string>> picked{std::vector<std::string>{}};
  {
    std::shared_ptr<Participant> p = Find(participant);
    std::lock_guard<std::mutex> lock(p->mu);
    const auto now = Now();
    Expire(*p, now);
    CapHolders(*p, who);
    Held held;
    std::vector<std::pair<std::size_t, std::string>> mine;
    for (const auto& [face, l] : p->faces) {
      if (l.holder != who) {
        held.elsewhere.insert(face);
      } else {
        mine.emplace_back(l.rank, face);
      }
    }
    std::sort(mine.begin(), mine.end());
    for (auto& [rank, face] : mine) held.mine.push_back(std::move(face));
    picked = pick(held);
    if (picked) {
      // The holder holds its latest answer only.
      std::erase_if(p->faces, [&](const auto& f) { return f.second.holder == who; });
      const auto expires =
          now + std::chrono::duration_cast<std::chrono::steady_clock::duration>(lease);
      for (std::size_t i = 0; i < picked->size(); ++i) {
        p->faces[(*picked)[i]] = Lease{who, expires, i};
      }
    }
  }
  Sweep();
  return picked;
}

std::optional<double> SurveyHandouts::SecondsToFirstExpiry(const std::string& participant,
                                                           const std::string& holder) {
  std::shared_ptr<Participant> p = Find(participant);
  std::lock_guard<std::mutex> lock(p->mu);
  const auto now = Now();
  Expire(*p, now);
  std::optional<std::chrono::steady_clock::time_point> first;
  for (const auto& [face, l] : p->faces) {
    if (l.holder == HolderName(holder)) continue;
    if (!first || l.expires < *first) first = l.expires;
  }
  if (!first) return std::nullopt;
  return std::chrono::duration<double>(*first - now).count();
}

std::size_t SurveyHandouts::LiveLeases() {
  std::vector<std::shared_ptr<Participant>> all;
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (const auto& [id, p] : participants_) all.push_back(p);
  }
  const auto now = Now();
  std::size_t n = 0;
  for (const auto& p : all) {
    std::lock_guard<std::mutex> lock(p->mu);
    n += static_cast<std::size_t>(std::count_if(
        p->faces.begin(), p->faces.end(), [&](const auto& f) { return f.second.expires > now; }));
  }
  return n;
}

}  // namespace smiled::server
