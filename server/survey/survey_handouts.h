// server/survey/survey_handouts.h — the faces GET /v1/survey/next has handed out and not yet
// seen rated (issue 15): one participant on two tablets, or one tablet whose request is
// retried while a rating is in flight, is never handed a face that is out with another
// hand-out of that participant.
//
// A hand-out is a lease of (participant, face) held by a holder: the `tablet_id` a request
// names (the survey page sends one per tablet), or, for requests without one, the
// participant's one untagged holder: a client that names no tablet (curl, an older tablet
// app) gets the same faces when it asks again, as before leases, and two such clients of one
// participant share them (the store's second-rating refusal keeps their ratings single). A face
// leased to one holder is not handed to any other holder of the participant until the lease expires
// (--survey-lease seconds after the hand-out, default 600: a face handed out and never rated comes
// back then); the same holder asking again gets its faces again (the same answer to a replayed
// request) and its leases renewed. A rating stored for the face ends the question for good (the
// store never hands out a rated face), whether or not the lease has expired.
//
// A holder holds only its latest answer: the leases of faces it was handed before and not in
// its new answer end at once, and its faces still leased and unrated are offered to it first
// (Held::mine, in the order it was handed them), so a tablet asking again gets the same faces
// even when the store's order has changed meanwhile (other participants' ratings, new faces)
// and never gathers more than one answer's worth (a probe saw one tablet hold all 64 faces
// after 12 polls, and the participant's other tablet refused). At most kMaxHolders holders
// per participant hold leases: a new one ends the leases of the one whose last hand-out is
// the oldest (the number of tablet ids is the client's to choose). That is why survey/next
// needs the ingest token whenever tokens are configured (ingest_routes.cpp): only the
// survey's own tablets can name holders, so no outside client can end a tablet's leases.
//
// Leases live in this process's memory: a restart forgets them (a face out on a tablet may
// then be handed out again), which is why POST /v1/responses refuses a second rating of one
// (participant, face) by itself (store.h InsertResponses): a participant's ratings count
// once per face whatever the hand-outs were.
//
// Usage:
//   SurveyHandouts handouts;
//   auto faces = handouts.HandOut(participant, tablet_id, lease, [&](const auto& held) {
//     return PickFaces(held.mine, held.elsewhere);  // under the participant's lock
//   });
//
// Thread-safety: every method may be called from any thread. HandOut runs `pick` while
// holding the participant's lock (other participants are not blocked), so the pick and its
// leases are one step: two concurrent hand-outs of one participant never share a face.
#ifndef SMILED_SERVER_SURVEY_SURVEY_HANDOUTS_H_
#define SMILED_SERVER_SURVEY_SURVEY_HANDOUTS_H_

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "smiled/status.h"

namespace smiled::server {

class SurveyHandouts {
 public:
  using Clock = std::function<std::chrono::steady_clock::time_point()>;
  // What a pick is told, the participant's unexpired leases: `elsewhere`, the faces held by
  // its other holders (the pick must not return any of them), and `mine`, the faces this
  // holder holds, in the order of the answer that handed them out (the pick offers those
  // still unrated first).
  struct Held {
    std::set<std::string> elsewhere;
    std::vector<std::string> mine;
  };
  using Pick = std::function<Result<std::vector<std::string>>(const Held&)>;
  // Holders of one participant that hold leases at once (see above).
  static constexpr std::size_t kMaxHolders = 8;

  // `clock` empty: the steady clock.
  explicit SurveyHandouts(Clock clock = {});

  // Runs `pick` under the participant's lock with the participant's leases, then leases the
  // faces it returned to `holder` for `lease` (renewing them when `holder` held them
  // already) and ends `holder`'s other leases. A holder beyond kMaxHolders first ends the
  // leases of the least recently served other holder. `holder` empty: the participant's
  // untagged holder. Returns pick's answer, or its error (then `holder`'s leases stay).
  Result<std::vector<std::string>> HandOut(const std::string& participant,
                                           const std::string& holder,
                                           std::chrono::duration<double> lease, const Pick& pick);

  // Seconds until the first lease of `participant` held by another holder than `holder`
  // expires (`holder` empty: the untagged holder); nullopt when there is none.
  std::optional<double> SecondsToFirstExpiry(const std::string& participant,
                                             const std::string& holder);

  // The participant has rated `face` (a stored response): its lease, if any, ends. Then a
  // participant whose every face is rated is told the survey is complete, not to wait.
  void Release(const std::string& participant, const std::string& face);

  // Leases not yet expired, over all participants (for tests and metrics).
  std::size_t LiveLeases();

 private:
  struct Lease {
    std::string holder;
    std::chrono::steady_clock::time_point expires;
    std::size_t rank = 0;  // the face's place in the answer that handed it out
  };
  struct Participant {
    std::mutex mu;                       // held for a whole hand-out
    std::map<std::string, Lease> faces;  // GUARDED_BY(mu): face id -> its lease
  };

  std::chrono::steady_clock::time_point Now() const;
  // The lease holder of a request: its tablet id, or "#" (not a valid tablet id) for none.
  static std::string HolderName(const std::string& tablet) { return tablet.empty() ? "#" : tablet; }
  std::shared_ptr<Participant> Find(const std::string& participant);
  // Drops expired leases of `p` (its mu held).
  void Expire(Participant& p, std::chrono::steady_clock::time_point now) const;
  // Ends the leases of the least recently served holders of `p` other than `who` until at
  // most kMaxHolders - 1 others hold any (its mu held).
  static void CapHolders(Participant& p, const std::string& who);
  // Every so often: forgets participants whose leases have all expired.
  void Sweep();

  Clock clock_;
  std::mutex mu_;
  std::map<std::string, std::shared_ptr<Participant>> participants_;  // GUARDED_BY(mu_)
  std::uint64_t calls_ = 0;                                           // GUARDED_BY(mu_)
};

}  // namespace smiled::server

#endif  // SMILED_SERVER_SURVEY_SURVEY_HANDOUTS_H_
