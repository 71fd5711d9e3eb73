#!/usr/bin/env bash
# Installs the system libraries m2p-eval needs, where they are missing, on Debian/Ubuntu:
# FluidSynth (libfluidsynth3) for the stimuli's audio, and what the tests need (Chromium, Firefox
# ESR, WebKitGTK's WebDriver with Xvfb and GStreamer's H.264/AAC decoders, a PostgreSQL server).
# Elsewhere it says what to install.
set -euo pipefail

need=()
if ! ldconfig -p 2>/dev/null | grep -q 'libfluidsynth\.so'; then
  need+=(libfluidsynth3)
fi
for extra in "$@"; do  # PACKAGE or PACKAGE:COMMAND, e.g. chromium, postgresql:pg_ctlcluster
  package="${extra%%:*}" command="${extra#*:}"  # COMMAND may be a file's path, or "dpkg"
  if [ "$command" = dpkg ]; then
    dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q 'ok installed' || need+=("$package")
  elif [ "${command#/}" != "$command" ]; then [ -e "$command" ] || need+=("$package")
  else command -v "$command" >/dev/null 2>&1 || need+=("$package"); fi
done
[ ${#need[@]} -eq 0 ] && exit 0

if ! command -v apt-get >/dev/null 2>&1; then
  echo "m2p-eval needs these system packages: ${need[*]} (FluidSynth 2.x as a shared library)." >&2
  echo "Install them with your system's package manager (e.g. 'brew install fluid-synth'), then run again." >&2
  exit 1
fi
sudo=""
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then sudo="sudo"; else
    echo "m2p-eval needs: ${need[*]}; run 'apt-get install ${need[*]}' as root, then run again." >&2
    exit 1
  fi
fi
echo "installing system packages: ${need[*]}"
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get install -y -q "${need[@]}" >/dev/null 2>&1 \
  || { $sudo apt-get update -q >/dev/null && $sudo apt-get install -y -q "${need[@]}" >/dev/null; }
