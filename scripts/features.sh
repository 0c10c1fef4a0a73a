# Sourced by scripts/env.sh (after it sets CARGO_TARGET_DIR): the one place that decides which feature set a
# build uses and where each feature set is built. It only defines functions; nothing runs when it is sourced.
#
# Two feature sets, each with its own build directory, so that no build ever replaces the other's binary
# (a test run and a demo run, one after the other or at the same time, each keep their own `debug/homer`):
#   gpu   `--features gpu`   $CARGO_TARGET_DIR       (default ~/.cache/homer-target: the tests' and CI's build,
#                                                      whose persistent cache must stay warm)
#   cpu   no features        $CARGO_TARGET_DIR/cpu
# Which one:
#   scripts/test.sh  gpu wherever a Vulkan driver is installed, Mesa's lavapipe included (it runs the GPU
#                    kernels on the CPU, so they are tested everywhere); cpu without one or with HOMER_NO_GPU.
#   scripts/demo.sh  gpu only where a hardware GPU has a Vulkan driver (lavapipe alone gains nothing: `--device
#                    auto` never picks a software adapter); cpu otherwise. HOMER_NO_GPU=1 forces cpu, HOMER_GPU=1 gpu.
#   the others      eval_{fern,nerf,synth_gs,init,init_synth}.sh run the gpu build's `debug/homer` (the one the
#                    tests built; built with `--features gpu` if missing), gpu_bench.sh builds gpu,
#                    eval_phantom.sh and eval_inpaint.sh run their benchmark targets in the gpu build (a bench
#                    target replaces no binary), and bench_synth.sh builds featureless, in the cpu directory.
#
# A hardware GPU is a device `vulkaninfo --summary` lists that is not a CPU device (deviceType
# PHYSICAL_DEVICE_TYPE_CPU: Mesa's llvmpipe/lavapipe, SwiftShader). Without vulkaninfo (Debian: vulkan-tools) the
# only sign trusted is NVIDIA's: its kernel driver's /dev/nvidia0 together with its Vulkan driver's manifest
# (nvidia_icd.json), both of which exist only where the proprietary driver drives a GPU. Mesa's manifests for AMD
# and Intel are installed with mesa-vulkan-drivers whether or not such a GPU is there, and /dev/dri also exists for
# virtual GPUs, so other GPUs need vulkaninfo (or HOMER_GPU=1).
#
# Overrides (the tests feed fixtures through them):
#   HOMER_VULKANINFO_SUMMARY=FILE  the text `vulkaninfo --summary` would print; `absent`: as if it were not installed
#   HOMER_VULKAN_ICD_DIR=DIR       the Vulkan drivers' manifests (default /usr/share/vulkan/icd.d; the NVIDIA sign is
#                                  also looked for in /etc/vulkan/icd.d)
#   HOMER_NVIDIA_DEVICE=PATH       the NVIDIA device node (default /dev/nvidia0)
#
# Functions: homer_test_features, homer_demo_features (set homer_feature_set to gpu|cpu and homer_feature_why to a
# reason), homer_target_dir SET, homer_bin SET, homer_cargo SET SUBCOMMAND ARGS..., homer_hardware_gpu.

# The build directory of a feature set.
homer_target_dir() {
  case "${1:-}" in
    gpu) printf '%s\n' "$CARGO_TARGET_DIR" ;;
    cpu) printf '%s\n' "$CARGO_TARGET_DIR/cpu" ;;
    *) echo "homer_target_dir: unknown feature set '${1:-}' (gpu or cpu)" >&2; return 2 ;;
  esac
}

# The homer binary a feature set's build makes.
homer_bin() {
  local dir
  dir="$(homer_target_dir "${1:-}")" || return
  printf '%s\n' "$dir/debug/homer"
}

# cargo SUBCOMMAND with the feature set's features, in its build directory: `homer_cargo gpu test --locked`.
homer_cargo() {
  local set="${1:-}" sub="${2:-}" dir
  dir="$(homer_target_dir "$set")" || return
  [ -n "$sub" ] || { echo "homer_cargo: usage: homer_cargo gpu|cpu SUBCOMMAND [ARGS...]" >&2; return 2; }
  shift 2
  local features=()
  if [ "$set" = gpu ]; then
    features=(--features gpu)
  fi
  CARGO_TARGET_DIR="$dir" cargo "$sub" "${features[@]}" "$@"
}

homer__icd_dir() {
  printf '%s\n' "${HOMER_VULKAN_ICD_DIR:-/usr/share/vulkan/icd.d}"
}

# The text of `vulkaninfo --summary` (or of the fixture); fails where vulkaninfo is not installed.
homer__vulkaninfo_summary() {
  local fixture="${HOMER_VULKANINFO_SUMMARY:-}"
  if [ -n "$fixture" ]; then
    [ "$fixture" != absent ] || return 1
    if [ ! -r "$fixture" ]; then
      echo "features: HOMER_VULKANINFO_SUMMARY=$fixture cannot be read: taken as no vulkaninfo" >&2
      return 1
    fi
    cat "$fixture"
    return 0
  fi
  command -v vulkaninfo >/dev/null 2>&1 || return 1
  # It fails (and prints no device) where no driver loads: that is an answer too, no GPU.
  if command -v timeout >/dev/null 2>&1; then
    XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}" timeout 60 vulkaninfo --summary 2>/dev/null || true
  else
    XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}" vulkaninfo --summary 2>/dev/null || true
  fi
}

# One line per device of a `vulkaninfo --summary` text on stdin: deviceType, deviceName, driverName, separated
# by the unit separator (\037).
homer__vulkan_devices() {
  awk '
    function flush() {
      if (seen) printf "%s\037%s\037%s\n", type, name, driver
      seen = 0; type = ""; name = ""; driver = ""
    }
    function value(line) { sub(/^[^=]*=[ \t]*/, "", line); sub(/[ \t\r]*$/, "", line); return line }
    /^GPU[0-9]+:/ { flush(); seen = 1; next }
    /^[^ \t]/ { flush(); next }
    seen && /^[ \t]+deviceType[ \t]*=/ { type = value($0) }
    seen && /^[ \t]+deviceName[ \t]*=/ { name = value($0) }
    seen && /^[ \t]+driverName[ \t]*=/ { driver = value($0) }
    END { flush() }
  '
}

# Succeeds where the machine has a hardware GPU with a Vulkan driver; sets homer_gpu_why either way.
homer_hardware_gpu() {
  homer_gpu_why=""
  local summary
  if summary="$(homer__vulkaninfo_summary)"; then
    local type name driver lower cpu_devices="" found=""
    while IFS=$'\037' read -r type name driver; do
      lower="${name,,} ${driver,,}"
      if [ -n "$type" ] && [ "$type" != PHYSICAL_DEVICE_TYPE_CPU ] \
        && [[ "$lower" != *llvmpipe* && "$lower" != *lavapipe* && "$lower" != *swiftshader* ]]; then
        [ -n "$found" ] || found="$name ($type)"
      else
        cpu_devices="${cpu_devices:+$cpu_devices, }${name:-unnamed} (${type:-no type})"
      fi
    done < <(printf '%s\n' "$summary" | homer__vulkan_devices)
    if [ -n "$found" ]; then
      homer_gpu_why="vulkaninfo lists a hardware GPU: $found"
      return 0
    fi
    if [ -n "$cpu_devices" ]; then
      homer_gpu_why="vulkaninfo lists only CPU devices: $cpu_devices"
    else
      homer_gpu_why="vulkaninfo lists no Vulkan device"
    fi
    return 1
  fi
  # No vulkaninfo: NVIDIA's kernel device plus NVIDIA's Vulkan manifest.
  local node="${HOMER_NVIDIA_DEVICE:-/dev/nvidia0}" dirs=() dir json manifest=""
  dirs=("$(homer__icd_dir)")
  [ -n "${HOMER_VULKAN_ICD_DIR:-}" ] || dirs+=(/etc/vulkan/icd.d)
  for dir in "${dirs[@]}"; do
    for json in "$dir"/*.json; do
      [ -f "$json" ] || continue
      case "${json##*/}" in
        nvidia*) manifest="$json"; break 2 ;;
      esac
      if grep -qi 'nvidia' "$json" 2>/dev/null; then
        manifest="$json"
        break 2
      fi
    done
  done
  if [ -e "$node" ] && [ -n "$manifest" ]; then
    homer_gpu_why="no vulkaninfo, but NVIDIA's $node and Vulkan driver $manifest are there"
    return 0
  fi
  homer_gpu_why="no vulkaninfo (Debian: vulkan-tools) to list the Vulkan devices and no NVIDIA GPU with its Vulkan driver ($node, nvidia_icd.json): taken as no hardware GPU"
  return 1
}

# The tests' feature set: gpu wherever a Vulkan driver is installed (lavapipe included).
homer_test_features() {
  local icd
  icd="$(homer__icd_dir)"
  if [ -n "${HOMER_NO_GPU:-}" ]; then
    homer_feature_set=cpu
    homer_feature_why="HOMER_NO_GPU is set"
  elif compgen -G "$icd/*.json" >/dev/null; then
    homer_feature_set=gpu
    homer_feature_why="a Vulkan driver is installed ($icd)"
  else
    homer_feature_set=cpu
    homer_feature_why="no Vulkan driver in $icd"
  fi
}

# The demo's (the main job's) feature set: gpu only with a hardware GPU.
homer_demo_features() {
  if [ -n "${HOMER_NO_GPU:-}" ]; then
    homer_feature_set=cpu
    homer_feature_why="HOMER_NO_GPU is set"
  elif [ -n "${HOMER_GPU:-}" ]; then
    homer_feature_set=gpu
    homer_feature_why="HOMER_GPU is set"
  elif homer_hardware_gpu; then
    homer_feature_set=gpu
    homer_feature_why="$homer_gpu_why"
  else
    homer_feature_set=cpu
    homer_feature_why="$homer_gpu_why"
  fi
}
