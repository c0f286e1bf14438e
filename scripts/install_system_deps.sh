#!/usr/bin/env bash
# Debian packages the project needs at run time: EGL/Mesa for headless MuJoCo rendering, libusb for open3d,
# and the FFmpeg libraries that torchcodec (LeRobot's video decoder) loads; without them LeRobot falls
# back to PyAV with a traceback in every log.
# Installs what is missing when run as root; otherwise prints the command to run.
set -euo pipefail
needed=(libegl1 libegl-mesa0 libgl1-mesa-dri libusb-1.0-0
        libavcodec59 libavformat59 libavutil57 libswresample4 libswscale6 libavdevice59 libavfilter8)
missing=()
for pkg in "${needed[@]}"; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
done
[ ${#missing[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null; then
  apt-get update -qq && apt-get install -y -qq "${missing[@]}"
else
  echo "Missing system packages: ${missing[*]}. Install them with: sudo apt-get install -y ${missing[*]}" >&2
  exit 1
fi
