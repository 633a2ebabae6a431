// server/trainer/trainer_json.h — the wire form of the trainer's status
// (GET /v1/model "training", /readyz): see proto/openapi.json TrainingStatus.
#ifndef SMILED_SERVER_TRAINER_TRAINER_JSON_H_
#define SMILED_SERVER_TRAINER_TRAINER_JSON_H_

#include <nlohmann/json.hpp>

#include "server/trainer/trainer.h"

namespace smiled::server {

nlohmann::json TrainingStatusToJson(const TrainingStatus& status);

}  // namespace smiled::server

#endif  // SMILED_SERVER_TRAINER_TRAINER_JSON_H_
