#!/usr/bin/env bash
# Installs the Debian packages of docker/debian-packages.txt for the given stages
# (default: build test). Installs nothing that is already there.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
stages=("$@")
[[ ${#stages[@]} -gt 0 ]] || stages=(build test)
want=()
while read -r name rest; do
  [[ -z $name || $name == \#* ]] && continue
  for s in "${stages[@]}"; do
    if [[ " $rest " == *" $s "* ]]; then want+=("$name"); break; fi
  done
done <"$here/docker/debian-packages.txt"
sudo=""
[[ $(id -u) -eq 0 ]] || sudo="sudo"
missing=()
for p in "${want[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
done
if [[ ${#missing[@]} -gt 0 ]]; then
  echo "installing: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  # Packages with a daemon (nginx, used only for `nginx -t` in the docker checks) must not
  # start it: policy-rc.d answering 101 ("action forbidden") for the install, if none exists.
  policy=/usr/sbin/policy-rc.d
  if [[ ! -e $policy ]]; then
    printf '#!/bin/sh\nexit 101\n' | $sudo tee "$policy" >/dev/null
    $sudo chmod 755 "$policy"
    trap '$sudo rm -f "$policy"' EXIT
  fi
  $sudo apt-get update -qq
  $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
# Browser tests drive Debian's chromium through playwright-core from npm (never a
# downloaded browser). Node.js comes with the machine; Debian's nodejs otherwise.
if [[ " ${stages[*]} " == *" test "* ]]; then
  if ! command -v npm >/dev/null 2>&1; then
    $sudo apt-get install -y -qq --no-install-recommends nodejs npm
  fi
fi
# three.js for the animation player page (server/web/package-lock.json), which the build
# embeds in the binary: npm ci into server/web/node_modules unless it holds the locked
# version already (the build itself never downloads).
if [[ " ${stages[*]} " == *" build "* ]]; then
  if ! command -v npm >/dev/null 2>&1; then
    $sudo apt-get install -y -qq --no-install-recommends nodejs npm
  fi
  web="$here/server/web"
  want=$(node -p "require('$web/package-lock.json').packages['node_modules/three'].version")
  have=$(node -p "try { require('$web/node_modules/three/package.json').version } catch (e) { '' }")
  if [[ $want != "$have" ]]; then
    (cd "$web" && npm ci --ignore-scripts --no-audit --no-fund)
  fi
fi
